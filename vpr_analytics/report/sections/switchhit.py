"""SwitchHit (thesis chapter 4, figs. 4.1, 4.4-4.8): per stored run, the technique chosen per
query along the query sequence (switchhit_decisions), the share per technique, correct counts
vs the members and the McNemar comparison with each member (switchhit_systems), and PR curves
with the posterior as SwitchHit's score (pr_curves), all as `vpr switchhit` stored them."""

from __future__ import annotations

import json
from dataclasses import dataclass

import polars as pl

from ...analytics.switchhit_report import SYSTEM
from .. import charts
from ..data import ReportData
from ..items import Entry
from ..marks import MAX_MARKS, query_blocks

SECTION = ("switchhit", "SwitchHit",
           "SwitchHit answers with the primary unless its posterior P(M | z) is at most theta, then switches to "
           "the most complementary untried technique (docs/methods.md §4), with k-fold cross-validation.")
MAX_RUNS = 3  # newest single-combination runs shown per dataset


@dataclass
class Run:
    dataset: str
    run: str
    techniques: list[str]
    config: dict
    decisions: pl.DataFrame
    systems: pl.DataFrame | None = None  # switchhit_systems rows (None: stored before they were)

    @property
    def label(self) -> str:
        return " > ".join(self.techniques)

    @property
    def settings(self) -> str:
        c = self.config
        keys = ("threshold", "folds", "ranking", "reference", "order", "likelihood", "calibration", "evidence")
        return ", ".join(f"{k} {c[k]}" for k in keys if k in c)


def runs(data: ReportData, ds: str) -> list[Run]:
    """The newest stored single-combination runs of `ds` whose members are all selected."""
    meta = data.rows("switchhit_runs", ds)
    decisions = data.rows("switchhit_decisions", ds)
    if meta is None or decisions is None:
        return []
    out = []
    for row in meta.sort("created_at", descending=True).iter_rows(named=True):
        techniques = list(row["techniques"])
        rows = decisions.filter(pl.col("run") == row["run"])
        if rows["combination"].n_unique() != 1 or rows["combination"][0] != "+".join(techniques):
            continue  # an --all-combinations run: its ranking is printed by the command, not charted
        if data.selected is not None and not set(techniques) <= set(data.selected):
            continue
        systems = data.rows("switchhit_systems", ds, run=row["run"])
        if systems is None:
            data.note(f"{ds}: SwitchHit run {row['run']} has no stored comparison with its members (stored by an "
                      f"older version): run `vpr switchhit -d {ds} -t {','.join(techniques)}` again")
        out.append(Run(ds, row["run"], techniques, json.loads(row["config"]), rows.sort("query_id"),
                       None if systems is None else systems.sort("position")))
        if len(out) == MAX_RUNS:
            break
    return out


def compared(data: ReportData, ds: str) -> list[Run]:
    """The runs of `runs` whose comparison with the members is stored."""
    return [run for run in runs(data, ds) if run.systems is not None]


def pattern(data: ReportData, datasets: list[str]) -> list | None:
    (ds,) = datasets
    out = []
    for run in runs(data, ds):
        title = f"SwitchHit {run.label} on {ds}: technique chosen per query"
        # blocks x techniques rectangles must stay within MAX_MARKS
        block = query_blocks(run.decisions.height, MAX_MARKS, n_series=len(run.techniques))
        if run.decisions.height <= MAX_MARKS:  # one tick per query fits
            out.append(charts.correct_strip(run.decisions, x="query_id", x_title="Query id", y="chosen",
                                            y_title="Chosen technique", title=title, note=run.settings))
            continue
        shares = (run.decisions.with_columns((pl.col("query_id") // block * block).alias("block_start"))
                  .group_by("block_start", "chosen").agg(pl.len().alias("n"))
                  .with_columns((pl.col("n") / pl.col("n").sum().over("block_start")).alias("share"),
                                (pl.col("block_start") + block - 1).alias("block_end")))
        out.append(charts.block_strip(shares, y_title="Chosen technique", title=title,
                                      note=f"{run.decisions.height:,} queries aggregated into blocks of {block} "
                                           f"for display; {run.settings}"))
    return out or None


def share(data: ReportData, datasets: list[str]) -> list | None:
    (ds,) = datasets
    out = [charts.share_chosen(run.systems.filter(pl.col("system") != SYSTEM),  # type: ignore[union-attr]
                               f"SwitchHit {run.label} on {ds}: share of queries per technique")
           for run in compared(data, ds)]
    return out or None


def correct(data: ReportData, datasets: list[str]) -> list | None:
    (ds,) = datasets
    out = [charts.correct_counts(run.systems, f"SwitchHit {run.label} on {ds}: correct queries vs members",  # type: ignore[arg-type]
                                 highlight=[SYSTEM])
           for run in compared(data, ds)]
    return out or None


def pr(data: ReportData, datasets: list[str]) -> list | None:
    (ds,) = datasets
    out = []
    for run in runs(data, ds):
        points = data.curves(ds, SYSTEM, run.run)
        if points is not None:
            out.append(charts.pr_curves(points, f"SwitchHit {run.label} on {ds}: PR curves",
                                        note="SwitchHit's score: its posterior"))
    return out or None


COMPARISON_COLUMNS = ["system", "n_correct", "accuracy", "accuracy_low", "accuracy_high", "auc_pr", "ep",
                      "n_first_only", "n_second_only", "z", "p_value", "p_holm", "significant", "z_significant"]


def comparison(data: ReportData, datasets: list[str]) -> list | None:
    (ds,) = datasets
    out = []
    for run in compared(data, ds):
        assert run.systems is not None
        out.append((f"SwitchHit {run.label} on {ds} vs its members (McNemar: first = switchhit)",
                    run.systems.select(COMPARISON_COLUMNS), f"{run.systems['verdict'][0]}. Settings: {run.settings}."))
    return out or None


ENTRIES = [
    Entry("switch-pattern", "switchhit", "the technique SwitchHit chose per query (switchhit_decisions)", pattern),
    Entry("switch-share", "switchhit", "share of queries per technique of a SwitchHit run (switchhit_systems)", share),
    Entry("switchhit-correct", "switchhit", "correct queries of SwitchHit vs its members", correct),
    Entry("switchhit-pr", "switchhit", "PR curves of SwitchHit (posterior) and its members", pr),
    Entry("switchhit-comparison", "switchhit", "SwitchHit vs each member: McNemar, AUC-PR, EP", comparison,
          kind="table"),
]
