"""`vpr lake check`: verify the manifest, every committed file against it and data_schema/,
and that no file on disk holding data is missing from it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from .lake import Lake, file_sha256
from .manifest import MANIFEST, Manifest, diagnose
from .schema import all_schemas


@dataclass(frozen=True)
class Problem:
    file: str
    problem: str


RECOVER = "run `vpr lake recover`"


def check_manifest(lake: Lake) -> tuple[Manifest | None, list[Problem]]:
    """The manifest if it can be trusted, and every problem of it: invalid JSON, wrong shape,
    entries outside the lake, lost (no manifest but data files on disk)."""
    manifest, problems = diagnose(lake.root / MANIFEST, lake.root)
    if problems:
        return None, [Problem(MANIFEST, f"{where + ' ' if where else ''}{problem}; {RECOVER}")
                      for where, problem in problems]
    if manifest is None:
        orphans = lake.unlisted(Manifest())[1]
        if orphans:
            return None, [Problem(MANIFEST, f"no manifest, but {len(orphans)} data file(s) on disk; {RECOVER}")]
        manifest = Manifest()
    return manifest, []


def check_lake(lake: Lake, *, hashes: bool = True) -> list[Problem]:
    """Every problem found: a damaged or lost manifest, missing, truncated or altered files,
    schema drift, id ranges, and data files on disk the manifest does not list."""
    manifest, problems = check_manifest(lake)
    if manifest is None:
        return problems
    schemas = all_schemas()
    for rel, meta in sorted(manifest.files.items()):
        path = lake.root / rel
        table = Path(rel).parts[0]
        spec = schemas.get(table)
        if spec is None:
            problems.append(Problem(rel, f"belongs to no declared table ({table})"))
            continue
        if not path.is_file():
            problems.append(Problem(rel, "is missing" if not path.exists() else "is not a regular file"))
            continue
        if hashes and file_sha256(path) != meta.get("sha256"):
            problems.append(Problem(rel, "content hash differs from the one recorded at commit"))
        try:
            pf = pq.ParquetFile(path)
            got = pf.schema_arrow
            rows = pf.metadata.num_rows
        except (pa.ArrowException, OSError) as exc:
            problems.append(Problem(rel, f"is not a readable Parquet file ({str(exc).splitlines()[0]})"))
            continue
        want = spec.arrow_schema(with_partitions=False)
        if [(f.name, f.type) for f in got] != [(f.name, f.type) for f in want]:
            problems.append(Problem(rel, f"schema {got.names} does not match data_schema/{table}.toml"))
        if rows != meta.get("rows"):
            problems.append(Problem(rel, f"has {rows} rows, {meta.get('rows')} recorded at commit"))
    for rel in lake.unlisted(manifest)[1]:
        problems.append(Problem(rel, f"is on disk with {_rows(lake.root / rel)} but not in the manifest; {RECOVER}"))
    if not problems:
        problems += _check_id_ranges(lake)
    return problems


def _rows(path: Path) -> str:
    try:
        return f"{pq.ParquetFile(path).metadata.num_rows} row(s) of data"
    except (pa.ArrowException, OSError):
        return "content that is not readable Parquet"


def check_outcomes(lake: Lake) -> list[Problem]:
    """Recompute outcomes with sql/outcomes/outcomes.sql from the stored scores and compare.

    Only techniques stored in full qualify (top-K storage cannot reproduce them).
    """
    import polars as pl

    from .engine import Engine

    out: list[Problem] = []
    with Engine(lake.root) as eng:
        full = eng.query("SELECT dataset, technique FROM techniques WHERE top_k IS NULL ORDER BY ALL").rows()
        datasets = sorted({d for d, _ in full})
        for dataset in datasets:
            techs = [t for d, t in full if d == dataset]
            with eng.pipeline("lake_check") as p:  # the SQL of outcomes/outcomes, over one pass of the scores
                p.step("gt_scores", "metrics/gt_scores", dataset=dataset)
                p.step("gt_ranks", "metrics/gt_ranks", dataset=dataset)
                p.step("list_tops", "metrics/list_tops", dataset=dataset)
                again = p.fetch_one(p.step("again", "outcomes/outcomes", dataset=dataset))
            again = again.filter(pl.col("technique").is_in(techs))
            stored = eng.query("SELECT * FROM outcomes WHERE dataset = $d ORDER BY technique, query_id", {"d": dataset})
            stored = stored.filter(pl.col("technique").is_in(techs))
            for tech in techs:
                a = again.filter(pl.col("technique") == tech).sort("query_id")
                b = stored.filter(pl.col("technique") == tech).sort("query_id")
                if not a.equals(b):
                    out.append(Problem(f"outcomes/dataset={dataset}/technique={tech}",
                                       "differs from the outcomes recomputed from the stored scores"))
    return out


def _check_id_ranges(lake: Lake) -> list[Problem]:
    """GT and score ids within each dataset's 0..Q-1 and 0..R-1."""
    from .engine import Engine

    out: list[Problem] = []
    # the files were just checked against their hashes (or the user chose --no-hashes)
    with Engine(lake.root, verify=False) as eng:
        for table in ("ground_truth", "scores", "outcomes"):
            ref_col = "top1_ref_id" if table == "outcomes" else "ref_id"
            bad = eng.query(
                f"""SELECT t.dataset, count(*) AS n FROM {table} t JOIN datasets d USING (dataset)
                    WHERE t.query_id < 0 OR t.query_id >= d.n_queries OR t.{ref_col} < 0 OR t.{ref_col} >= d.n_refs
                    GROUP BY t.dataset"""
            )
            for dataset, n in bad.rows():
                out.append(Problem(f"{table}/dataset={dataset}", f"{n} row(s) with ids outside the dataset's range"))
    return out
