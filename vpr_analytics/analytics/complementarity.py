"""Pairwise complementarity of techniques (docs/methods.md §2, thesis chapter 3), composed from sql/complementarity/.

Each statistic is one SQL file: the 2x2 table (`pair_contingency`), `complementarity`
(C_BA = T / M), `mape` ((T + W + X) / Y), `jaccard_overlap` over proposed matches, and
`bounds` (min / median / max of C_BA over datasets). `pair_table` runs the first four and
their join (`complementarity/pair_table`) as one pipeline, one query.
"""

from __future__ import annotations

from dataclasses import dataclass

import polars as pl

from ..engine import Engine
from ..errors import VprError

PAIR_KEY = ["dataset", "primary", "secondary"]
CLI_COLUMNS = [
    "dataset", "primary", "secondary", "both_correct", "primary_only", "secondary_only", "both_wrong",
    "complementarity", "mape", "jaccard_overlap",
]
RESULT_COLUMNS = [
    "dataset", "primary", "secondary", "both_correct", "primary_only", "secondary_only", "both_wrong", "n_queries",
    "complementarity", "mape", "jaccard_overlap", "jaccard_distance", "jaccard_undefined",
]
BOUNDS_COLUMNS = ["primary", "secondary", "n_datasets", "lower", "median", "upper"]


def dataset_techniques(engine: Engine, dataset: str) -> list[str]:
    """The techniques that have outcomes in `dataset`, sorted."""
    frame = engine.query(
        "SELECT DISTINCT technique FROM outcomes WHERE dataset = $dataset ORDER BY technique", {"dataset": dataset}
    )
    return frame["technique"].to_list()


def _check_techniques(dataset: str, known: list[str], techniques: list[str] | None) -> list[str]:
    if techniques is None:
        techniques = known
    unknown = [t for t in techniques if t not in known]
    if unknown:
        raise VprError(f"unknown technique(s) {', '.join(unknown)} in dataset {dataset}; it has: {', '.join(known) or 'none'}")
    if len(techniques) < 2:
        raise VprError(
            f"complementarity needs at least two techniques, dataset {dataset} gives {len(techniques)}: "
            f"{', '.join(techniques) or 'none'}"
        )
    return list(techniques)


def pair_table(engine: Engine, dataset: str, techniques: list[str] | None = None) -> pl.DataFrame:
    """Every ordered pair of distinct techniques of `dataset` with all docs/methods.md §2 pair statistics.

    Columns RESULT_COLUMNS; rows sorted by primary, secondary. `techniques` restricts both
    members of a pair to that list (default: every technique of the dataset).
    """
    known = dataset_techniques(engine, dataset)
    techniques = _check_techniques(dataset, known, techniques)
    with engine.pipeline("pair_table") as p:
        p.step("pair_contingency", "complementarity/pair_contingency", dataset=dataset)
        p.step("pair_complementarity", "complementarity/complementarity")
        p.step("pair_mape", "complementarity/mape")
        p.step("pair_jaccard", "complementarity/jaccard_overlap", dataset=dataset)
        p.step("pair_table", "complementarity/pair_table", techniques=techniques)
        return p.fetch_one("pair_table").select(RESULT_COLUMNS)


def complementarity_table(
    engine: Engine, dataset: str, techniques: list[str] | None = None, primary: list[str] | None = None
) -> pl.DataFrame:
    """The `vpr complementarity` rows: CLI_COLUMNS, optionally only the given primaries."""
    table = pair_table(engine, dataset, techniques)
    if primary:
        known = table["primary"].unique().to_list()
        unknown = [p for p in primary if p not in known]
        if unknown:
            raise VprError(f"--primary {', '.join(unknown)} is not among the techniques compared in {dataset}")
        table = table.filter(pl.col("primary").is_in(primary))
    return table.select(CLI_COLUMNS)


@dataclass
class Bounds:
    """Bounds over datasets, and the pairs that some of the datasets cannot provide."""

    table: pl.DataFrame  # BOUNDS_COLUMNS + n_defined
    missing: dict[str, list[str]]  # technique -> datasets it is absent from
    undefined: pl.DataFrame  # pairs with a NaN C_BA on some dataset: primary, secondary, datasets


def bounds(engine: Engine, datasets: list[str], techniques: list[str] | None = None) -> Bounds:
    """L, Q, U (min, median, max) of C_BA per ordered pair over `datasets` (docs/methods.md §2).

    A pair counts only the datasets holding both techniques (n_datasets); datasets where
    C_BA is NaN (the primary never wrong) are left out of the bounds and listed.
    """
    if not datasets:
        raise VprError("bounds need at least one --dataset")
    per_dataset = {ds: dataset_techniques(engine, ds) for ds in datasets}
    everywhere = sorted({t for ts in per_dataset.values() for t in ts})
    if techniques is not None:
        unknown = [t for t in techniques if t not in everywhere]
        if unknown:
            raise VprError(f"unknown technique(s) {', '.join(unknown)}: in none of the datasets {', '.join(datasets)}")
        everywhere = list(techniques)
    missing = {t: [ds for ds in datasets if t not in per_dataset[ds]] for t in everywhere}
    missing = {t: dss for t, dss in missing.items() if dss}
    frames = []
    for ds in datasets:
        present = [t for t in everywhere if t in per_dataset[ds]]
        if len(present) >= 2:
            frames.append(pair_table(engine, ds, present).select(*PAIR_KEY, "complementarity"))
    if not frames:
        raise VprError(f"no dataset among {', '.join(datasets)} has two of the techniques to pair")
    per_pair = pl.concat(frames)
    table = engine.sql("complementarity/bounds", inputs={"pair_complementarity": per_pair}).with_columns(
        pl.col(c).cast(pl.Float64).fill_null(float("nan")) for c in ("lower", "median", "upper")
    )
    undefined = (
        per_pair.filter(pl.col("complementarity").is_nan())
        .group_by("primary", "secondary", maintain_order=True)
        .agg(pl.col("dataset").alias("datasets"))
    )
    return Bounds(table.select(*BOUNDS_COLUMNS, "n_defined"), missing, undefined)
