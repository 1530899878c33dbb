"""`vpr pipeline`: from a dataset name to its report (what `make report DATASET=NAME` runs).

1. data: reuse the dataset when the lake has it (unless --reingest); else ingest VPR-Bench
   precomputed matches when --data-dir is a VPR-Bench tree that has them, else the registry's
   image folders (fetched first when missing and downloadable) with the default techniques;
2. every analysis, each by its own `vpr` command run in this process (so each writes its
   result tables exactly as when run by hand): metrics, complementarity, mcnemar, oracle
   subsets, SwitchHit on a default combination, SwitchFuse (when the units' techniques
   exist), the fusion of every technique, voting with every scheme;
3. the report, which opens with the findings: every stored system against the best single
   technique (`vpr leaderboard`).
A step whose command is not installed, or whose inputs the dataset cannot give (e.g. one
technique only), is skipped with a note; any other failure stops the pipeline.
"""

from __future__ import annotations

import contextlib
import io
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import click

from ..engine import Engine
from ..errors import VprError
from ..lake import Lake
from ..slug import slugify
from .common import Context, note, pass_ctx

THESIS_COMBINATION = ["netvlad", "amosnet", "cohog"]  # one of the thesis's Corridor combinations (SPEC 4)
ORACLE_SIZES = (1, 2, 3, 4)


@dataclass
class Step:
    name: str
    argv: list[str]
    optional: bool = False  # a VprError skips it (with a note) instead of stopping the pipeline


def run_vpr(lake_root: Path, argv: list[str], *, quiet: bool = True) -> str:
    """Run one `vpr` command in this process and return what it printed on stdout."""
    from .main import cli

    out = io.StringIO()
    with contextlib.redirect_stdout(out) if quiet else contextlib.nullcontext():
        cli.main(args=["--lake", str(lake_root), *argv], prog_name="vpr", standalone_mode=False)
    return out.getvalue()


def command_exists(path: list[str]) -> bool:
    from .main import cli

    group: click.Command | None = cli
    for name in path:
        if not isinstance(group, click.Group) or name not in group.commands:
            return False
        group = group.commands[name]
    return True


def vprbench_folder(data_dir: Path, dataset: str) -> str | None:
    """The name of `dataset`'s folder of precomputed matches when `data_dir` is a VPR-Bench tree."""
    matches = data_dir / "precomputed_matches"
    if not matches.is_dir():
        return None
    for folder in sorted(matches.iterdir()):
        if folder.is_dir() and slugify(folder.name, "dataset") == dataset:
            return folder.name
    return None


def ingest_step(lake_root: Path, name: str, data_dir: Path, techniques: list[str]) -> Step:
    """How to bring the dataset into the lake (fetching its images first when needed)."""
    ds = slugify(name, "dataset")
    folder = vprbench_folder(data_dir, ds)
    if folder is not None:
        return Step("ingest vprbench", ["ingest", "vprbench", str(data_dir), "--dataset", folder,
                                        *[a for t in techniques for a in ("--technique", t)]])
    if not command_exists(["ingest", "images"]):
        raise VprError(f"dataset {name} is not in lake {lake_root} and this installation cannot ingest images "
                       f"(no `vpr ingest images`); ingest it first, e.g. `vpr ingest vprbench ROOT --dataset {name}`")
    from ..datasets.registry import get_entry

    entry = get_entry(name)
    try:
        entry.locate(data_dir)
    except VprError:
        archives = [src.url for src in entry.sources if src.kind == "archive"]
        if not archives:
            raise
        note(f"dataset {entry.name} is not under {data_dir}: fetching it ...")
        try:
            run_vpr(lake_root, ["fetch", entry.name, "--dest", str(data_dir)], quiet=False)
        except VprError as failed:
            looked = ", ".join(str(c) for c in entry.candidates(data_dir))
            raise VprError(
                f"dataset {entry.name} is not available: looked for {entry.queries}/ and {entry.refs}/ in {looked}, "
                f"and fetching it failed ({failed}). Download it by hand from {' or '.join(archives)}, unpack it into "
                f"{data_dir / entry.folders[0]}, or pass --data-dir DIR where it is.") from None
    extra = ["--techniques", ",".join(techniques)] if techniques else []
    return Step("ingest images", ["ingest", "images", "--dataset", entry.name, "--data-dir", str(data_dir), *extra])


def default_combination(lake_root: Path, dataset: str, techniques: list[str]) -> list[str]:
    """SwitchHit's default list: the thesis's (netvlad, amosnet, cohog) when all are there, else
    the three most accurate techniques (ties by id), the most accurate one as primary."""
    if all(t in techniques for t in THESIS_COMBINATION):
        return list(THESIS_COMBINATION)
    with Engine(lake_root) as engine:
        frame = engine.query(
            "SELECT technique, avg(CAST(correct AS DOUBLE)) AS accuracy FROM outcomes WHERE dataset = $d "
            "GROUP BY technique ORDER BY accuracy DESC, technique", {"d": dataset})
    return [t for t in frame["technique"].to_list() if t in techniques][:3]


def analysis_steps(lake_root: Path, dataset: str, techniques: list[str], switchhit: list[str] | None) -> list[Step]:
    """Every analysis of the dataset, as `vpr` commands (see the module docstring)."""
    only = [a for t in techniques for a in ("--technique", t)]
    steps = [Step("metrics", ["metrics", "--dataset", dataset, *only])]
    if len(techniques) < 2:
        note(f"dataset {dataset} has one technique ({', '.join(techniques)}): only its metrics are computed")
        return steps
    steps += [
        Step("complementarity", ["complementarity", "--dataset", dataset, *only]),
        Step("mcnemar", ["mcnemar", "--dataset", dataset, *only]),
        *[Step(f"oracle size {k}", ["oracle", "--dataset", dataset, "--size", str(k), "--top", "1", *only])
          for k in ORACLE_SIZES if k <= len(techniques)],
    ]
    combo = switchhit or default_combination(lake_root, dataset, techniques)
    steps.append(Step(f"switchhit {','.join(combo)}", ["switchhit", "--dataset", dataset, "--techniques", ",".join(combo)]))
    steps.append(Step("switchfuse", ["switchfuse", "--dataset", dataset], optional=True))
    steps.append(Step("fuse", ["fuse", "--dataset", dataset, "--techniques", ",".join(techniques)], optional=True))
    steps.append(Step("vote", ["vote", "--dataset", dataset, "--techniques", ",".join(techniques), "--scheme", "all"],
                      optional=True))
    return steps


def run_steps(lake_root: Path, steps: list[Step], echo: Callable[[str], None]) -> list[str]:
    """Run `steps` in order; the names of those skipped."""
    skipped = []
    for step in steps:
        if not command_exists(step.argv[:2] if step.argv[0] == "ingest" else step.argv[:1]):
            note(f"pipeline: skipping {step.name}: `vpr {step.argv[0]}` is not installed here")
            skipped.append(step.name)
            continue
        start = time.perf_counter()
        try:
            run_vpr(lake_root, step.argv, quiet=not step.name.startswith("ingest"))
        except VprError as exc:
            if not step.optional:
                raise VprError(f"pipeline step {step.name} failed: {exc}") from None
            note(f"pipeline: skipping {step.name}: {exc}")
            skipped.append(step.name)
            continue
        echo(f"pipeline: {step.name} done ({time.perf_counter() - start:.1f} s)")
    return skipped


def run_analyses(lake_root: Path, dataset: str, techniques: list[str] | None = None,
                 switchhit: list[str] | None = None, echo: Callable[[str], None] = lambda text: None) -> list[str]:
    """Every analysis of a dataset already in the lake; the names of the steps skipped."""
    known = Lake(lake_root).partition_values("techniques", "technique", dataset=dataset)
    return run_steps(lake_root, analysis_steps(lake_root, dataset, techniques or known, switchhit), echo)


@click.command("pipeline")
@click.option("--dataset", "-d", "name", required=True, help="Dataset name (lake id, VPR-Bench or registry name).")
@click.option("--data-dir", type=click.Path(path_type=Path), default=Path("data/raw"), show_default=True,
              help="Where the dataset's files are (a VPR-Bench tree, or the registry's image folders).")
@click.option("--out", type=click.Path(path_type=Path), default=None, help="Report file (default: reports/NAME.html).")
@click.option("--techniques", "-t", "techniques", default=None,
              help="Comma-separated techniques to ingest and analyse (default: the ingest's defaults / all).")
@click.option("--switchhit", "switchhit", default=None,
              help="SwitchHit's ordered list A,B,C (default: netvlad,amosnet,cohog if present, else the 3 most accurate).")
@click.option("--reingest", is_flag=True, help="Ingest again even when the lake has the dataset.")
@pass_ctx
def pipeline_command(ctx: Context, name: str, data_dir: Path, out: Path | None, techniques: str | None,
                     switchhit: str | None, reingest: bool) -> None:
    """Fetch (if needed), ingest, run every analysis and write the report of one dataset.

    Example: vpr pipeline --dataset corridor --data-dir ../shared/datasets/vpr-bench --out reports/corridor.html
    """
    from ..report.build import write_report

    ds = slugify(name, "dataset")
    wanted = [slugify(t.strip(), "technique") for t in (techniques or "").split(",") if t.strip()]
    lake = Lake(ctx.lake_root)
    echo = lambda text: click.echo(text, err=True)  # noqa: E731 - progress goes to stderr
    if reingest or ds not in lake.partition_values("datasets", "dataset"):
        run_steps(ctx.lake_root, [ingest_step(ctx.lake_root, name, data_dir, wanted)], echo)
    else:
        note(f"lake {ctx.lake_root} already has dataset {ds}: reusing it (pass --reingest to ingest again)")
    known = lake.partition_values("techniques", "technique", dataset=ds)
    if ds not in lake.partition_values("datasets", "dataset"):
        raise VprError(f"ingest did not put dataset {ds} into lake {ctx.lake_root}")
    missing = [t for t in wanted if t not in known]
    if missing:
        raise VprError(f"dataset {ds} has no technique {missing[0]!r}; it has: {', '.join(known)}")
    combo = [slugify(t.strip(), "technique") for t in switchhit.split(",")] if switchhit else None
    run_analyses(ctx.lake_root, ds, wanted or known, combo, echo)
    target = out or Path("reports") / f"{ds}.html"
    with Engine(ctx.lake_root) as engine:
        result = write_report(engine, lake, [ds], target, techniques=wanted or None)
    echo(f"pipeline: wrote {result.path} ({result.n_bytes / 1e6:.2f} MB; sections {', '.join(result.sections)})")
