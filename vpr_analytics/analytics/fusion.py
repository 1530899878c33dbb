"""Score fusion and the multi-process fusion (MPF) baseline of docs/methods.md §5.

The fusion is a pipeline of SQL steps (`add_fusion_steps`) over a selection
`fusion_selection(system, query_id, technique)`: the selected lists' stored similarities
(`fusion/list_scores`), normalised by `fusion/normalised` (the one definition of D^, which
voting's confidence reads too), the K-th values of truncated lists normalised alike (the
upper bounds), and `fusion/fused_matches`. The techniques may differ per query and per
system, so one query serves a fixed set ("fuse all", `vpr fuse`), MPF (a set per fold) and
SwitchFuse (a set per query), and several systems at once.

Edge rules: a constant vector normalises to eps everywhere (fusion/normalised); each
normalised value is floored to a multiple of 2^-40 before summing, so sums are exact
integers whatever order the engine adds them in, and refs with equal sums tie (lowest ref
id wins; fusion/fused_matches). Values closer than that (or than double precision of the
vector's range, which the min-max normalisation itself cannot separate) count as equal.

Top-K storage (`ingest --top-k K`): min and max come from `score_stats`, so every stored
normalised value is exact; a ref outside a technique's top-K counts with the lower bound
eps. Each fused row says whether that mattered: `match_exact` (the fused match, hence
`correct`, is provably the full-matrix one) and `score_exact` (fused_score is exact, else a
lower bound). Both are always true when every fused technique stores whole vectors.
"""

from __future__ import annotations

import hashlib
import json
from datetime import UTC, datetime

import numpy as np
import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..lake import Lake
from ..schema import schema
from ..settings.analyses import MpfSettings
from ..sqlpipeline import Pipeline
from .catalog import dataset_query_ids, dataset_techniques

EPS = 0.001
"""Floor of a normalised similarity, D^ = max((D - min D) / (max D - min D) - eps, eps) (docs/methods.md §5)."""

SYSTEM = "fusion"  # the system name of a one-system selection
RESCUE_STATUSES = ("rescued", "lost", "kept", "missed")


def fixed_selection(query_ids: np.ndarray, techniques: list[str]) -> pl.DataFrame:
    """The same techniques for every query: a (query_id, technique) frame."""
    if not techniques:
        raise VprError("nothing to fuse: no technique given")
    ids = np.asarray(query_ids, dtype=np.int32)
    return pl.DataFrame({
        "query_id": np.repeat(ids, len(techniques)),  # query-major, techniques in order
        "technique": list(techniques) * ids.size,
    }, schema={"query_id": pl.Int32, "technique": pl.String})


def _checked_selection(engine: Engine, dataset: str, selection: pl.DataFrame) -> pl.DataFrame:
    """(system, query_id, technique) rows, distinct, after checks; `system` defaults to SYSTEM."""
    missing = {"query_id", "technique"} - set(selection.columns)
    if missing:
        raise VprError(f"fusion selection lacks column(s) {sorted(missing)}")
    system = pl.col("system").cast(pl.String) if "system" in selection.columns else pl.lit(SYSTEM)
    sel = selection.select(system.alias("system"), pl.col("query_id").cast(pl.Int32),
                           pl.col("technique").cast(pl.String)).unique()
    if sel["technique"].null_count() or sel["query_id"].null_count() or sel["system"].null_count():
        raise VprError("fusion selection has null systems, query ids or techniques")
    unknown = sorted(set(sel["technique"].to_list()) - set(dataset_techniques(engine, dataset)))
    if unknown:
        raise VprError(f"cannot fuse technique(s) {unknown}: not in dataset {dataset}")
    return sel.sort("system", "query_id", "technique")


def _coded(selection: pl.DataFrame) -> tuple[pl.DataFrame, list[str]]:
    """The checked selection with each system name replaced by its index in the sorted names
    (Int32), and those names: the fusion groups its millions of rows by (system, query, ref),
    which DuckDB does much faster over integers than over strings. The order is kept."""
    names = sorted(set(selection["system"].to_list()))
    code = pl.col("system").replace_strict(names, list(range(len(names))), return_dtype=pl.Int32)
    return selection.with_columns(code), names


def _decoded(frame: pl.DataFrame, names: list[str]) -> pl.DataFrame:
    """A step's result with the system indices of `_coded` back as names."""
    return frame.with_columns(pl.col("system").replace_strict(list(range(len(names))), names,
                                                              return_dtype=pl.String))


def check_eps(eps: float) -> float:
    if not 0 < eps < 0.5:
        raise VprError(f"eps must be in (0, 0.5), got {eps}")
    return float(eps)


def add_fusion_steps(p: Pipeline, dataset: str, *, eps: float = EPS, selection: str = "fusion_selection",
                     prefix: str = "fusion") -> str:
    """Add the fusion of the step `selection` (system, query_id, technique) to `p`; the name of
    the fused step (system, query_id, fused_ref_id, fused_score, n_fused, correct, match_exact,
    score_exact). `prefix` names the steps (two fusions in one pipeline)."""
    eps = check_eps(eps)
    sel = {"fusion_selection": selection}
    p.step(f"{prefix}_points", "fusion/list_scores", inputs=sel, dataset=dataset)
    p.step(f"{prefix}_normalised", "fusion/normalised", inputs={"normalise_values": f"{prefix}_points"}, eps=eps)
    p.step(f"{prefix}_kth", "fusion/list_kth", inputs=sel, dataset=dataset)
    p.step(f"{prefix}_upper", "fusion/normalised", inputs={"normalise_values": f"{prefix}_kth"}, eps=eps)
    return p.step(f"{prefix}_fused", "fusion/fused_matches", dataset=dataset, eps=eps,
                  inputs={**sel, "fusion_normalised": f"{prefix}_normalised", "fusion_upper": f"{prefix}_upper"})


def fuse_systems(engine: Engine, dataset: str, selection: pl.DataFrame, *, eps: float = EPS) -> pl.DataFrame:
    """Fuse, for each system and query, the techniques `selection` (system, query_id, technique)
    names; one row per system and query (see `fuse_selection`), sorted by system, query_id."""
    check_eps(eps)
    coded, names = _coded(_checked_selection(engine, dataset, selection))
    with engine.pipeline("fusion") as p:
        p.frame("fusion_selection", coded)
        return _decoded(p.fetch_one(add_fusion_steps(p, dataset, eps=eps)), names)


def fuse_and_rescue(engine: Engine, dataset: str, selection: pl.DataFrame, *,
                    eps: float = EPS) -> tuple[pl.DataFrame, pl.DataFrame]:
    """`fuse_systems` and the rescue analysis of every system of `selection` (see `rescue`), one pipeline."""
    check_eps(eps)
    coded, names = _coded(_checked_selection(engine, dataset, selection))
    with engine.pipeline("fusion") as p:
        p.frame("fusion_selection", coded)
        fused = add_fusion_steps(p, dataset, eps=eps)
        p.step("rescue", "fusion/rescue", dataset=dataset, inputs={"fusion_result": fused})
        out = p.fetch(fused, "rescue")
    return _decoded(out[0], names), _decoded(out[1], names)


def fuse_selection(engine: Engine, dataset: str, selection: pl.DataFrame, *, eps: float = EPS) -> pl.DataFrame:
    """Fuse, for each query, the techniques `selection` names for it (docs/methods.md §5).

    Returns one row per query of the selection: query_id, fused_ref_id, fused_score
    (max of the summed normalised vectors / number fused), n_fused, correct, match_exact,
    score_exact (see the module docstring: false only under top-K storage).
    """
    return fuse_systems(engine, dataset, selection.drop("system", strict=False), eps=eps).drop("system")


def fuse_fixed(engine: Engine, dataset: str, techniques: list[str], *, eps: float = EPS) -> pl.DataFrame:
    """Fuse the same techniques for every query of `dataset` (e.g. "fuse all")."""
    return fuse_selection(engine, dataset, fixed_selection(dataset_query_ids(engine, dataset), techniques), eps=eps)


def exactness_note(fused: pl.DataFrame, system: str = "fusion") -> str | None:
    """One line when some of `fused`'s rows are bounds (top-K storage), else None.

    It bounds the accuracy the full matrices would give: every exact row counts as it is,
    every other row could go either way.
    """
    n_match = int((~fused["match_exact"]).sum())
    n_score = int((~fused["score_exact"]).sum())
    if not n_match and not n_score:
        return None
    exact_hits = int((fused["match_exact"] & fused["correct"]).sum())
    n = fused.height
    return (f"{system}: top-K storage: the fused match of {n_match} of {n} queries is not provably the "
            f"full-matrix one (refs outside a technique's top-K count as eps), so the full-matrix accuracy "
            f"lies in [{exact_hits / n:.4f}, {(exact_hits + n_match) / n:.4f}]; fused_score is a lower bound "
            f"for {n_score}")


def _mpf_frames(p: Pipeline, candidates: list[str], folds: pl.DataFrame, size: int) -> None:
    if size < 1:
        raise VprError(f"--mpf-size must be at least 1, got {size}")
    if size > len(candidates):
        raise VprError(f"--mpf-size {size} is more than the {len(candidates)} candidate techniques")
    p.frame("fusion_folds", folds.select(pl.col("query_id").cast(pl.Int32), pl.col("fold").cast(pl.Int32)))
    p.frame("fusion_candidates", pl.DataFrame({"technique": sorted(set(candidates))}, schema={"technique": pl.String}))


def add_mpf_steps(p: Pipeline, dataset: str, candidates: list[str], folds: pl.DataFrame, *, size: int = MpfSettings.mpf_size,
                  system: str = "mpf") -> tuple[str, str]:
    """Add MPF's choice per fold (`mpf_choice`) and its selection rows for `system`
    (`mpf_selection`) to `p`; their step names."""
    _mpf_frames(p, candidates, folds, size)
    p.step("mpf_choice", "fusion/mpf_selection", dataset=dataset, size=int(size))
    return "mpf_choice", p.step("mpf_selection", "fusion/fold_selection", system=system)


def mpf_choice(engine: Engine, dataset: str, candidates: list[str], folds: pl.DataFrame, *,
               size: int = MpfSettings.mpf_size) -> pl.DataFrame:
    """Per held-out fold, the `size` candidates with the best training-fold accuracy.

    `folds` is a (query_id, fold) frame (see analytics.folds.fold_frame). Returns fold,
    technique, rank (1 = best), train_n_correct, train_n_queries, train_accuracy.
    """
    with engine.pipeline("mpf") as p:
        _mpf_frames(p, candidates, folds, size)
        return p.fetch_one(p.step("mpf_choice", "fusion/mpf_selection", dataset=dataset, size=int(size)))


def mpf_selection(folds: pl.DataFrame, choice: pl.DataFrame) -> pl.DataFrame:
    """Every query gets the techniques chosen for its fold: a (query_id, technique) frame."""
    return (folds.select(pl.col("query_id").cast(pl.Int32), pl.col("fold").cast(pl.Int32))
            .join(choice.select("fold", "technique"), on="fold", how="inner")
            .select("query_id", "technique").sort("query_id", "technique"))


def mpf(engine: Engine, dataset: str, candidates: list[str], folds: pl.DataFrame, *,
        size: int = MpfSettings.mpf_size, eps: float = EPS) -> tuple[pl.DataFrame, pl.DataFrame]:
    """The MPF baseline: (per-query fused result, per-fold choice), one pipeline."""
    check_eps(eps)
    with engine.pipeline("mpf") as p:
        choice_step, selection_step = add_mpf_steps(p, dataset, candidates, folds, size=size)
        fused_step = add_fusion_steps(p, dataset, eps=eps, selection=selection_step)
        fused, choice = p.fetch(fused_step, choice_step)
    return fused.drop("system"), choice


def rescue(engine: Engine, dataset: str, selection: pl.DataFrame, fused: pl.DataFrame) -> pl.DataFrame:
    """Per query: n_selected, n_selected_correct (alone), fused_correct, status (thesis fig. 5.9).

    status is 'rescued' (every selected technique alone wrong, fusion right), 'lost' (fusion
    wrong although a selected technique is right), 'kept' (both right) or 'missed'. With a
    `system` column in both frames, per system (the column is kept).
    """
    keep = "system" in selection.columns
    system = pl.col("system").cast(pl.String) if "system" in fused.columns else pl.lit(SYSTEM)
    result = fused.select(system.alias("system"), pl.col("query_id").cast(pl.Int32), pl.col("correct").cast(pl.Boolean))
    out = engine.sql("fusion/rescue", dataset=dataset, inputs={
        "fusion_selection": _checked_selection(engine, dataset, selection), "fusion_result": result})
    return out if keep else out.drop("system")


def rescue_counts(per_query: pl.DataFrame) -> pl.DataFrame:
    """status, n_queries, share for every status (zero counts included), in a fixed order."""
    total = per_query.height
    counts = dict(per_query.group_by("status").len().iter_rows())
    n = [int(counts.get(s, 0)) for s in RESCUE_STATUSES]
    return pl.DataFrame({
        "status": list(RESCUE_STATUSES),
        "n_queries": n,
        "share": [c / total if total else float("nan") for c in n],
    }, schema={"status": pl.String, "n_queries": pl.Int64, "share": pl.Float64})


def fuse_run_id(techniques: list[str], eps: float = EPS) -> str:
    """A stable id of a `vpr fuse` run: the techniques '+'-joined and a hash of the settings."""
    digest = hashlib.sha1(json.dumps({"techniques": list(techniques), "eps": eps}, sort_keys=True).encode())
    return f"{'+'.join(techniques)}-{digest.hexdigest()[:8]}"


def write_fuse(lake: Lake, dataset: str, techniques: list[str], fused: pl.DataFrame, *, eps: float = EPS,
               wait: bool = True) -> str:
    """Store a fixed-set fusion's per-query decisions (fuse_decisions) and its settings
    (fuse_runs), replacing the run's partitions, in one transaction; returns the run id."""
    run = fuse_run_id(techniques, eps)
    keys = [pl.lit(dataset).alias("dataset"), pl.lit(run).alias("run")]
    decisions = fused.with_columns(*keys)
    meta = pl.DataFrame({"dataset": [dataset], "run": [run], "techniques": [list(techniques)],
                         "combination": ["+".join(techniques)], "eps": [float(eps)],
                         "created_at": [datetime.now(UTC)]})
    with lake.transaction(wait=wait) as tx:
        for table, frame in (("fuse_decisions", decisions), ("fuse_runs", meta)):
            if schema(table).kind != "result":
                raise VprError(f"table {table} is not a result table")
            tx.replace(table, dataset=dataset, run=run)
            tx.write(table, frame.select(schema(table).column_names), origin="vpr fuse")
    return run
