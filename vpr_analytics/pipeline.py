"""From a dataset name to its report: what `vpr pipeline` and `make report [DATASET=NAME]` run.

1. data: `sample` ingests the embedded sample (VPR-Bench's Corridor, 10 techniques);
   otherwise VPR-Bench precomputed matches when `data_dir` is a VPR-Bench tree that has the
   dataset, else the registry's image folders (fetched first when missing and
   downloadable) with the default techniques. A dataset the lake already holds is reused
   only when it came from the same source and has every technique asked for; if not, the
   pipeline stops and says what the lake holds (`reingest` replaces it);
2. every analysis, each by the library function its `vpr` command calls (vpr_analytics/runs/),
   so each writes exactly the result tables the command writes: metrics, the protocol
   sweeps the dataset supports (tolerance when frame-aligned, radius with positions),
   complementarity, mcnemar, oracle subsets, SwitchHit on a default combination, SwitchFuse
   (when the units' techniques exist), the fusion of every technique, voting with every
   scheme, the recommendation (`vpr recommend`: the nested-CV grid over the techniques), and
   last the leaderboard of every stored system;
3. the report, built from those stored results; it opens with the findings.
A step whose inputs the dataset cannot give (e.g. one technique only) is skipped with a
note; any other failure stops the pipeline. Each step opens its own engine over the lake as
the step before left it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .engine import Engine
from .errors import VprError
from .ingest.core import IngestReport
from .ingest.provenance import Provenance, lake_provenance, mismatch
from .lake import Lake
from .runs.confidence import run_confidence, run_select
from .runs.fusion import run_fuse, run_switchfuse
from .runs.leaderboard import run_leaderboard
from .runs.metrics import run_metrics, run_sweep
from .runs.pairs import run_complementarity, run_mcnemar, run_oracle
from .runs.recommend import run_recommend
from .runs.switching import run_switchhit
from .runs.voting import run_vote
from .settings import OracleSettings, RecommendSettings, SelectSettings
from .settings.analyses import SELECT_MODES
from .slug import slugify

THESIS_COMBINATION = ["netvlad", "amosnet", "cohog"]  # one of the thesis's Corridor combinations (docs/methods.md §4)
ORACLE_SIZES = (1, 2, 3, 4)
ALL_SCHEMES = "all"

Echo = Callable[[str], None]


@dataclass
class Step:
    name: str
    run: Callable[[Engine, Lake], Any]
    optional: bool = False  # a VprError skips it (with a note) instead of stopping the pipeline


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
        from .ingest.sample import SAMPLE_SOURCE, sample_techniques

        return Provenance("sample", SAMPLE_SOURCE, tuple(techniques or sample_techniques()))
    ds = slugify(name, "dataset")
    folder = vprbench_folder(data_dir, ds)
    if folder is not None:
        from .ingest.vprbench import technique_folders

        found = sorted(technique_folders(data_dir / "precomputed_matches" / folder))
        return Provenance("vprbench", str(data_dir), tuple(techniques or found))
    from .datasets.registry import load_registry
    from .extractors import DEFAULT_TECHNIQUES

    registry = load_registry()
    entry = registry.get(name) or registry.get(ds)
    if entry is None:
        return None
    try:
        root = entry.locate(data_dir)
    except VprError:
        return None
    return Provenance("images", str(root), tuple(techniques or DEFAULT_TECHNIQUES))


def images_ingest_available() -> bool:
    """True when this installation can describe images (the extractors' libraries import)."""
    try:
        import vpr_analytics.ingest.images  # noqa: F401
    except ImportError:
        return False
    return True


def ingest_kind(data_dir: Path, dataset: str, sample: bool) -> str:
    """sample, vprbench or images: how `ingest_dataset` brings `dataset` in."""
    return "sample" if sample else "vprbench" if vprbench_folder(data_dir, dataset) is not None else "images"


def ingest_dataset(lake: Lake, name: str, data_dir: Path, techniques: list[str], *, sample: bool = False,
                   replace: bool = False, wait: bool = True, note: Echo) -> IngestReport:
    """Bring the dataset into the lake (fetching its images first when needed), as `vpr ingest
    sample|vprbench|images` would; `replace` replaces everything the lake holds for it (the
    sample always does)."""
    if sample:
        from .ingest.sample import ingest_sample

        return ingest_sample(lake, wait=wait)
    ds = slugify(name, "dataset")
    folder = vprbench_folder(data_dir, ds)
    if folder is not None:
        from .ingest.vprbench import ingest_vprbench

        return ingest_vprbench(lake, data_dir, folder, techniques or None, replace_dataset=True if replace else None,
                               wait=wait)
    if not images_ingest_available():
        raise VprError(f"dataset {name} is not in lake {lake.root} and this installation cannot ingest images "
                       f"(the extractors' libraries are missing); ingest it first, e.g. "
                       f"`vpr ingest vprbench ROOT --dataset {name}`")
    from .datasets.registry import get_entry
    from .extractors import DEFAULT_TECHNIQUES
    from .ingest.images import ingest_images

    entry = get_entry(name)
    try:
        entry.locate(data_dir)
    except VprError:
        archives = [src.url for src in entry.sources if src.kind == "archive"]
        if not archives:
            raise
        note(f"dataset {entry.name} is not under {data_dir}: fetching it ...")
        from .datasets.fetch import fetch

        try:
            fetch(entry, data_dir)
        except VprError as failed:
            looked = ", ".join(str(c) for c in entry.candidates(data_dir))
            raise VprError(
                f"dataset {entry.name} is not available: looked for {entry.queries}/ and {entry.refs}/ in {looked}, "
                f"and fetching it failed ({failed}). Download it by hand from {' or '.join(archives)}, unpack it into "
                f"{data_dir / entry.folders[0]}, or pass --data-dir DIR where it is.") from None
    report, _ = ingest_images(lake, entry, data_dir, techniques or list(DEFAULT_TECHNIQUES),
                              replace_dataset=replace, wait=wait)
    return report


def bring_in(lake: Lake, name: str, data_dir: Path, wanted: list[str], *, sample: bool, reingest: bool,
             note: Echo, echo: Echo, wait: bool = True) -> IngestReport | None:
    """Ingest the dataset, or reuse the lake's copy when it is what this run asks for (see the
    module doc); the ingest's report, or None when the lake's copy is reused."""
    ds = slugify(name, "dataset")
    have = None
    if ds in lake.partition_values("datasets", "dataset"):
        with Engine(lake.root) as engine:
            have = lake_provenance(engine, ds)
    if have is None or reingest:
        start = time.perf_counter()
        report = ingest_dataset(lake, name, data_dir, wanted, sample=sample, replace=have is not None, wait=wait,
                                note=note)
        echo(f"pipeline: ingest {ingest_kind(data_dir, ds, sample)} done ({time.perf_counter() - start:.1f} s)")
        return report
    want = requested_source(name, data_dir, wanted, sample)
    if want is None:
        note(f"lake {lake.root} already has dataset {ds} from {have.describe()}: reusing it ({name} is not under "
             f"{data_dir} to compare with; pass --reingest to ingest again)")
        return None
    why = mismatch(have, want)
    if why is not None:
        raise VprError(f"lake {lake.root} already has dataset {ds} from {have.describe()}, but this run asks for "
                       f"{want.describe()}: {why}. Pass --reingest (make report ... REINGEST=1) to replace it, or "
                       f"--lake DIR to keep both")
    note(f"lake {lake.root} already has dataset {ds} from {have.describe()}: reusing it (pass --reingest to "
         "ingest again)")
    return None


def default_combination(metrics: Any, techniques: list[str]) -> list[str]:
    """SwitchHit's default list: the thesis's (netvlad, amosnet, cohog) when all are there, else
    the three most accurate techniques (ties by id), the most accurate one as primary; the
    accuracies are those of the metrics step (`metrics`: its MetricsRun)."""
    if all(t in techniques for t in THESIS_COMBINATION):
        return list(THESIS_COMBINATION)
    ranked = metrics.table.sort(["accuracy", "technique"], descending=[True, False])["technique"].to_list()
    return [t for t in ranked if t in techniques][:3]


def analysis_steps(lake: Lake | Path, dataset: str, techniques: list[str], switchhit: list[str] | None, *,
                   note: Echo = lambda text: None, wait: bool = True) -> list[Step]:
    """Every analysis of the dataset, as library calls (see the module docstring)."""
    lake = lake if isinstance(lake, Lake) else Lake(lake)
    done: dict[str, Any] = {}

    def metrics(engine: Engine, lake: Lake) -> None:
        done["metrics"] = run_metrics(engine, lake, dataset, wait=wait)

    steps = [Step("metrics", metrics), *sweep_steps(lake, dataset, wait=wait)]
    board = Step("leaderboard", lambda e, lk: run_leaderboard(e, lk, dataset, wait=wait))
    if len(techniques) < 2:
        note(f"dataset {dataset} has one technique ({', '.join(techniques)}): only its metrics are computed")
        return [*steps, board]
    def oracle_step(size: int) -> Callable[[Engine, Lake], Any]:
        return lambda e, lk: run_oracle(e, lk, dataset, size, techniques, OracleSettings(top=1), wait=wait)

    every = lake.partition_values("techniques", "technique", dataset=dataset)
    only = None if sorted(techniques) == every else techniques
    steps += [
        Step("complementarity", lambda e, lk: run_complementarity(e, lk, dataset, only, wait=wait)),
        Step("mcnemar", lambda e, lk: run_mcnemar(e, lk, dataset, techniques, every, wait=wait)),
        *[Step(f"oracle size {k}", oracle_step(k)) for k in ORACLE_SIZES if k <= len(techniques)],
    ]
    combo = switchhit

    def switch(engine: Engine, lake: Lake) -> None:
        run_switchhit(engine, lake, dataset, combo or default_combination(done["metrics"], techniques), wait=wait)

    steps.append(Step("switchhit " + (",".join(combo) if combo else "(default combination)"), switch))
    steps.append(Step("confidence", lambda e, lk: run_confidence(e, lk, dataset, techniques, wait=wait),
                      optional=True))

    def select(mode: str) -> Callable[[Engine, Lake], Any]:
        def step(engine: Engine, lake: Lake) -> None:  # on SwitchHit's list, to compare the two
            run_select(engine, lake, dataset, combo or default_combination(done["metrics"], techniques),
                       SelectSettings(mode=mode), wait=wait)
        return step

    steps += [Step(f"select {mode}", select(mode), optional=True) for mode in SELECT_MODES]
    steps.append(Step("switchfuse", lambda e, lk: run_switchfuse(e, lk, dataset, wait=wait), optional=True))
    steps.append(Step("fuse", lambda e, lk: run_fuse(e, lk, dataset, techniques, wait=wait), optional=True))
    steps.append(Step("vote", lambda e, lk: run_vote(e, lk, dataset, techniques, ALL_SCHEMES, wait=wait),
                      optional=True))
    steps.append(Step("recommend", lambda e, lk: run_recommend(e, lk, dataset, RecommendSettings(),
                                                               techniques=techniques, wait=wait, progress=False),
                      optional=True))
    return [*steps, board]


def sweep_steps(lake: Lake, dataset: str, *, wait: bool = True) -> list[Step]:
    """The protocol sweeps the dataset supports (tolerance when frame-aligned, radius with positions)."""
    from .analytics.protocol import DEFAULT_VALUES, sweep_support

    with Engine(lake.root) as engine:
        support = sweep_support(engine, dataset)

    def sweep(protocol: str) -> Callable[[Engine, Lake], Any]:
        return lambda e, lk: run_sweep(e, lk, dataset, protocol, DEFAULT_VALUES[protocol], wait=wait)

    return [Step(f"sweep {protocol}", sweep(protocol), optional=True)
            for protocol, why in support.items() if why is None]


def run_steps(lake: Lake, steps: list[Step], *, note: Echo, echo: Echo) -> list[str]:
    """Run `steps` in order, each with a fresh engine over the lake; the names of those skipped."""
    skipped = []
    for step in steps:
        start = time.perf_counter()
        try:
            with Engine(lake.root) as engine:
                step.run(engine, lake)
        except VprError as exc:
            if not step.optional:
                raise VprError(f"pipeline step {step.name} failed: {exc}") from None
            note(f"pipeline: skipping {step.name}: {exc}")
            skipped.append(step.name)
            continue
        echo(f"pipeline: {step.name} done ({time.perf_counter() - start:.1f} s)")
    return skipped


def run_analyses(lake_root: Path | Lake, dataset: str, techniques: list[str] | None = None,
                 switchhit: list[str] | None = None, *, note: Echo = lambda text: None,
                 echo: Echo = lambda text: None, wait: bool = True) -> list[str]:
    """Every analysis of a dataset already in the lake; the names of the steps skipped."""
    lake = lake_root if isinstance(lake_root, Lake) else Lake(lake_root)
    known = lake.partition_values("techniques", "technique", dataset=dataset)
    steps = analysis_steps(lake, dataset, techniques or known, switchhit, note=note, wait=wait)
    return run_steps(lake, steps, note=note, echo=echo)
