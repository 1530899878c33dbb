"""`vpr pipeline`: from a dataset name to its report (what `make report [DATASET=NAME]` runs).

1. data: `--sample` ingests the embedded sample (VPR-Bench's Corridor, 10 techniques);
   otherwise VPR-Bench precomputed matches when --data-dir is a VPR-Bench tree that has
   the dataset, else the registry's image folders (fetched first when missing and
   downloadable) with the default techniques. A dataset the lake already holds is reused
   only when it came from the same source and has every technique asked for; if not, the
   pipeline stops and says what the lake holds (--reingest replaces it);
2. every analysis, each by its own `vpr` command run in this process (so each writes its
   result tables exactly as when run by hand): metrics, the protocol sweeps the dataset
   supports (tolerance when frame-aligned, radius with positions), complementarity, mcnemar, oracle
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
from ..ingest.provenance import Provenance, lake_provenance, mismatch
from ..lake import Lake
from ..slug import slugify
from .common import Context, note, pass_ctx

THESIS_COMBINATION = ["netvlad", "amosnet", "cohog"]  # one of the thesis's Corridor combinations (docs/methods.md §4)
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

    command: click.Command | None = cli
    for name in path:
        if not isinstance(command, click.Group):
            return False
        command = command.get_command(click.Context(command), name)
        if command is None:
            return False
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


def requested_source(name: str, data_dir: Path, techniques: list[str], sample: bool) -> Provenance | None:
    """What this run would ingest (None when the data is not here: it would have to be fetched)."""
    if sample:
        from ..ingest.sample import SAMPLE_SOURCE, sample_techniques

        return Provenance("sample", SAMPLE_SOURCE, tuple(techniques or sample_techniques()))
    ds = slugify(name, "dataset")
    folder = vprbench_folder(data_dir, ds)
    if folder is not None:
        from ..ingest.vprbench import technique_folders

        found = sorted(technique_folders(data_dir / "precomputed_matches" / folder))
        return Provenance("vprbench", str(data_dir), tuple(techniques or found))
    from ..datasets.registry import load_registry
    from ..extractors import DEFAULT_TECHNIQUES

    registry = load_registry()
    entry = registry.get(name) or registry.get(ds)
    if entry is None:
        return None
    try:
        root = entry.locate(data_dir)
    except VprError:
        return None
    return Provenance("images", str(root), tuple(techniques or DEFAULT_TECHNIQUES))


def ingest_step(lake_root: Path, name: str, data_dir: Path, techniques: list[str], *, sample: bool = False,
                replace: bool = False) -> Step:
    """How to bring the dataset into the lake (fetching its images first when needed); `replace`
    replaces everything the lake holds for it (the sample always does)."""
    if sample:
        return Step("ingest sample", ["ingest", "sample"])
    ds = slugify(name, "dataset")
    folder = vprbench_folder(data_dir, ds)
    replacing = ["--replace-dataset"] if replace else []
    if folder is not None:
        return Step("ingest vprbench", ["ingest", "vprbench", str(data_dir), "--dataset", folder, *replacing,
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
    return Step("ingest images", ["ingest", "images", "--dataset", entry.name, "--data-dir", str(data_dir), *replacing,
                                  *extra])


def bring_in(lake_root: Path, name: str, data_dir: Path, wanted: list[str], *, sample: bool, reingest: bool,
             echo: Callable[[str], None]) -> None:
    """Ingest the dataset, or reuse the lake's copy when it is what this run asks for (see the module doc)."""
    ds = slugify(name, "dataset")
    lake = Lake(lake_root)
    have = None
    if ds in lake.partition_values("datasets", "dataset"):
        with Engine(lake_root) as engine:
            have = lake_provenance(engine, ds)
    if have is None or reingest:
        run_steps(lake_root, [ingest_step(lake_root, name, data_dir, wanted, sample=sample, replace=have is not None)],
                  echo)
        return
    want = requested_source(name, data_dir, wanted, sample)
    if want is None:
        note(f"lake {lake_root} already has dataset {ds} from {have.describe()}: reusing it ({name} is not under "
             f"{data_dir} to compare with; pass --reingest to ingest again)")
        return
    why = mismatch(have, want)
    if why is not None:
        raise VprError(f"lake {lake_root} already has dataset {ds} from {have.describe()}, but this run asks for "
                       f"{want.describe()}: {why}. Pass --reingest (make report ... REINGEST=1) to replace it, or "
                       f"--lake DIR to keep both")
    note(f"lake {lake_root} already has dataset {ds} from {have.describe()}: reusing it (pass --reingest to "
         "ingest again)")


def default_combination(lake_root: Path, dataset: str, techniques: list[str]) -> list[str]:
    """SwitchHit's default list: the thesis's (netvlad, amosnet, cohog) when all are there, else
    the three most accurate techniques (ties by id), the most accurate one as primary."""
    if all(t in techniques for t in THESIS_COMBINATION):
        return list(THESIS_COMBINATION)
    from ..analytics.metrics import technique_accuracy

    with Engine(lake_root) as engine:
        frame = technique_accuracy(engine, dataset).sort(["accuracy", "technique"], descending=[True, False])
    return [t for t in frame["technique"].to_list() if t in techniques][:3]


def analysis_steps(lake_root: Path, dataset: str, techniques: list[str], switchhit: list[str] | None) -> list[Step]:
    """Every analysis of the dataset, as `vpr` commands (see the module docstring)."""
    only = [a for t in techniques for a in ("--technique", t)]
    steps = [Step("metrics", ["metrics", "--dataset", dataset, *only]), *sweep_steps(lake_root, dataset)]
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


def sweep_steps(lake_root: Path, dataset: str) -> list[Step]:
    """The protocol sweeps the dataset supports (tolerance when frame-aligned, radius with positions)."""
    from ..analytics.protocol import DEFAULT_VALUES, sweep_support

    with Engine(lake_root) as engine:
        support = sweep_support(engine, dataset)
    return [Step(f"sweep {protocol}", ["metrics", "--dataset", dataset, "--sweep",
                                       f"{protocol}=" + ",".join(f"{v:g}" for v in DEFAULT_VALUES[protocol])],
                 optional=True)
            for protocol, why in support.items() if why is None]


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
@click.option("--dataset", "-d", "name", default=None,
              help="Dataset name (lake id, VPR-Bench or registry name); not needed with --sample.")
@click.option("--sample", is_flag=True,
              help="Use the embedded sample (VPR-Bench's Corridor, 10 techniques): no download, works offline.")
@click.option("--data-dir", type=click.Path(path_type=Path), default=Path("data/raw"), show_default=True,
              help="Where the dataset's files are (a VPR-Bench tree, or the registry's image folders).")
@click.option("--out", type=click.Path(path_type=Path), default=None, help="Report file (default: reports/NAME.html).")
@click.option("--techniques", "-t", "techniques", default=None,
              help="Comma-separated techniques to ingest and analyse (default: the ingest's defaults / all).")
@click.option("--switchhit", "switchhit", default=None,
              help="SwitchHit's ordered list A,B,C (default: netvlad,amosnet,cohog if present, else the 3 most accurate).")
@click.option("--reingest", is_flag=True,
              help="Ingest again, replacing what the lake holds for the dataset (needed when it came from elsewhere).")
@pass_ctx
def pipeline_command(ctx: Context, name: str | None, sample: bool, data_dir: Path, out: Path | None,
                     techniques: str | None, switchhit: str | None, reingest: bool) -> None:
    """Ingest (the embedded sample, a VPR-Bench tree or images), run every analysis and write the report of one dataset.

    Examples: vpr pipeline --sample (reports/corridor.html, offline);
    vpr pipeline --dataset corridor --data-dir VPRBENCH_ROOT --out reports/corridor.html
    """
    from ..ingest.sample import SAMPLE_DATASET
    from ..report.build import write_report

    if sample:
        if name is not None and slugify(name, "dataset") != SAMPLE_DATASET:
            raise VprError(f"--sample is dataset {SAMPLE_DATASET}; drop --dataset {name} or --sample")
        name = SAMPLE_DATASET
    if name is None:
        raise VprError("give --dataset NAME, or --sample for the embedded sample")
    ds = slugify(name, "dataset")
    wanted = [slugify(t.strip(), "technique") for t in (techniques or "").split(",") if t.strip()]
    lake = Lake(ctx.lake_root)
    echo = lambda text: click.echo(text, err=True)  # noqa: E731 - progress goes to stderr
    bring_in(ctx.lake_root, name, data_dir, wanted, sample=sample, reingest=reingest, echo=echo)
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
