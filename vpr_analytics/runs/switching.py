"""`vpr switchhit` (one ordered list, or every combination), stored with what the report shows of it."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import polars as pl

from ..analytics.switchhit import switchhit_decisions
from ..analytics.switchhit_report import (
    SYSTEM,
    member_outcomes,
    run_id,
    save_decisions,
    scored_outcomes,
    switchhit_combinations,
    switchhit_comparison,
    switchhit_summary,
)
from ..engine import Engine
from ..lake import Lake
from ..settings import SwitchHitSettings
from .common import curves_result, notes_of_warnings, pr_curve_rows

SYSTEM_COLUMNS = ["dataset", "run", "position", "system", "n_correct", "accuracy", "accuracy_low", "accuracy_high",
                  "share_chosen", "auc_pr", "ep", "n_first_only", "n_second_only", "z", "p_value", "p_holm",
                  "significant", "z_significant", "verdict"]


@dataclass
class SwitchHitRun:
    dataset: str
    run: str | None  # the stored run's id (None: not saved)
    techniques: list[str]
    decisions: pl.DataFrame  # DECISION_COLUMNS of analytics.switchhit
    members: pl.DataFrame  # each member alone: system, query_id, correct, score
    comparison: pl.DataFrame  # SwitchHit vs each member (switchhit_comparison)
    verdict: str  # the one-line verdict on the best member
    notes: list[str] = field(default_factory=list)  # undefined metrics of the comparison (with_metrics)

    @property
    def summary(self) -> pl.DataFrame:
        return switchhit_summary(self.decisions, self.members, self.techniques)


def run_switchhit(engine: Engine, lake: Lake, dataset: str, techniques: list[str],
                  settings: SwitchHitSettings = SwitchHitSettings(), *, save: bool = True, wait: bool = True,
                  with_metrics: bool = False) -> SwitchHitRun:
    """SwitchHit over the ordered `techniques` (docs/methods.md §4). With `save`: its decisions
    and settings (switchhit_decisions, switchhit_runs), each system's counts, share, AUC-PR,
    EP and McNemar against SwitchHit (switchhit_systems) and the PR curves (pr_curves), in
    one transaction. `with_metrics`: AUC-PR and EP in `comparison` also when not saving."""
    settings.validate()
    decisions = switchhit_decisions(engine, dataset, techniques, settings)
    members = member_outcomes(engine, dataset, techniques)
    notes: list[str] = []
    with notes_of_warnings(notes):
        if not with_metrics:  # AUC-PR and EP only for the stored table: its NaN are no news to the user
            warnings.simplefilter("ignore")
        comparison, verdict = switchhit_comparison(engine, decisions, members, techniques,
                                                   with_metrics=with_metrics or save)
    run = None
    if save:
        run = run_id(techniques, settings)
        shares = switchhit_summary(decisions, members, techniques).select("system", "share_chosen")
        systems = (comparison.join(shares, on="system", how="left")
                   .with_row_index("position").with_columns(
                       pl.col("position").cast(pl.Int32), pl.lit(dataset).alias("dataset"), pl.lit(run).alias("run"),
                       pl.lit(verdict).alias("verdict"))
                   .select(SYSTEM_COLUMNS))
        curves = pr_curve_rows(engine, dataset, SYSTEM, run, scored_outcomes(decisions, members))
        save_decisions(lake, dataset, decisions, techniques, settings, run=run, wait=wait, extra=[
            ("switchhit_systems", systems, {"dataset": dataset, "run": run}),
            curves_result(curves, dataset, SYSTEM, run)])
    return SwitchHitRun(dataset, run, techniques, decisions, members, comparison, verdict, notes)


def run_switchhit_combinations(engine: Engine, lake: Lake, dataset: str, techniques: list[str], size: int,
                               settings: SwitchHitSettings = SwitchHitSettings(), *, save: bool = True,
                               wait: bool = True) -> pl.DataFrame:
    """Every `size`-combination of `techniques`, each member as primary: the ranking by gain;
    with `save`, every run's decisions as one stored run (prefix all<size>)."""
    settings.validate()
    ranking, decisions = switchhit_combinations(engine, dataset, techniques, size, settings)
    if save:
        save_decisions(lake, dataset, decisions, techniques, settings,
                       run=run_id(techniques, settings, f"all{size}"), wait=wait)
    return ranking
