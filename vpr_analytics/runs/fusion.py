"""`vpr fuse` (a fixed set fused) and `vpr switchfuse`, stored with what the report shows of them."""

from __future__ import annotations

from dataclasses import dataclass, field

import polars as pl

from ..analytics import fusion
from ..analytics.metrics import system_metrics
from ..analytics.switchfuse import SwitchFuseResult, switchfuse, write_switchfuse
from ..analytics.units import load_units
from ..engine import Engine
from ..lake import Lake
from ..settings import SwitchFuseSettings
from .common import notes_of_warnings, pr_curve_rows

FAMILY = "switchfuse"


@dataclass
class FuseRun:
    row: pl.DataFrame  # system, techniques, n_correct, accuracy, auc_pr, ep
    run: str | None  # the stored run's id (None: not saved)
    notes: list[str] = field(default_factory=list)


def run_fuse(engine: Engine, lake: Lake, dataset: str, techniques: list[str], *, save: bool = True,
             wait: bool = True) -> FuseRun:
    """Fuse `techniques` for every query (docs/methods.md §5); with `save`, fuse_decisions and fuse_runs."""
    notes: list[str] = []
    fused = fusion.fuse_fixed(engine, dataset, techniques)
    bound = fusion.exactness_note(fused, "fuse")
    if bound:
        notes.append(bound)
    outcomes = fused.select(pl.lit("fuse").alias("system"), "query_id", "correct", pl.col("fused_score").alias("score"))
    with notes_of_warnings(notes):
        summary = system_metrics(engine, outcomes)
    row = summary.select("system", pl.lit(techniques, pl.List(pl.String)).alias("techniques"),
                         "n_correct", "accuracy", "auc_pr", "ep")
    run = fusion.write_fuse(lake, dataset, techniques, fused, wait=wait) if save else None
    return FuseRun(row, run, notes)


@dataclass
class SwitchFuseRun:
    result: SwitchFuseResult
    notes: list[str] = field(default_factory=list)


def run_switchfuse(engine: Engine, lake: Lake, dataset: str, settings: SwitchFuseSettings = SwitchFuseSettings(), *,
                   wait: bool = True) -> SwitchFuseRun:
    """SwitchFuse and its comparisons (docs/methods.md §5), stored: the switchfuse_* tables, the
    systems' PR curves (switchfuse_pr_curves) and the rescue counts, in one transaction
    (replacing the dataset's run)."""
    settings.validate()
    units, source = load_units(settings.units)
    notes: list[str] = []
    with notes_of_warnings(notes):
        result = switchfuse(engine, dataset, units, settings.switchhit(), mpf_size=settings.mpf_size, source=source)
    curves = pr_curve_rows(engine, dataset, FAMILY, result.run,
                           result.system_outcomes.select("system", "query_id", "correct", "score"))
    rescue = fusion.rescue_counts(result.rescue).with_columns(pl.lit(dataset).alias("dataset"))
    write_switchfuse(lake, result, wait=wait, extra=[("switchfuse_pr_curves", curves.drop("family"), {"dataset": dataset}),
                                                      ("switchfuse_rescue", rescue, {"dataset": dataset})])
    return SwitchFuseRun(result, [*result.notes, *notes])
