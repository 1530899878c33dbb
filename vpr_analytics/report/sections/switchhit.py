"""SwitchHit (thesis chapter 4, figs. 4.1, 4.4-4.8): per stored run, the technique chosen per
query along the query sequence, the share per technique, correct counts vs the members, PR
curves (posterior as SwitchHit's score) and the McNemar comparison with each member."""

from __future__ import annotations

import json
from dataclasses import dataclass

import polars as pl

from ...analytics import metrics, switchhit_report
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
        out.append(Run(ds, row["run"], techniques, json.loads(row["config"]), rows.sort("query_id")))
        if len(out) == MAX_RUNS:
            break
    return out


def _members(data: ReportData, run: Run) -> pl.DataFrame:
    return data.memo(("members", run.dataset, tuple(run.techniques)),
                     lambda: switchhit_report.member_outcomes(data.engine, run.dataset, run.techniques))


def _summary(data: ReportData, run: Run) -> pl.DataFrame:
    return data.memo(("summary", run.dataset, run.run),
                     lambda: switchhit_report.switchhit_summary(run.decisions, _members(data, run), run.techniques))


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
    out = [charts.share_chosen(_summary(data, run).filter(pl.col("system") != switchhit_report.SYSTEM),
                               f"SwitchHit {run.label} on {ds}: share of queries per technique")
           for run in runs(data, ds)]
    return out or None


def correct(data: ReportData, datasets: list[str]) -> list | None:
    (ds,) = datasets
    out = [charts.correct_counts(_summary(data, run), f"SwitchHit {run.label} on {ds}: correct queries vs members",
                                 highlight=[switchhit_report.SYSTEM])
           for run in runs(data, ds)]
    return out or None


def _system_outcomes(data: ReportData, run: Run) -> pl.DataFrame:
    sh = run.decisions.select(pl.lit(switchhit_report.SYSTEM).alias("system"), pl.col("query_id").cast(pl.Int64),
                              "correct", pl.col("posterior").cast(pl.Float64).alias("score"))
    members = _members(data, run).select("system", pl.col("query_id").cast(pl.Int64), "correct",
                                         pl.col("score").cast(pl.Float64))
    return pl.concat([members, sh])


def pr(data: ReportData, datasets: list[str]) -> list | None:
    (ds,) = datasets
    out = [charts.pr_curves(metrics.pr_curve_points(data.engine, _system_outcomes(data, run)),
                            f"SwitchHit {run.label} on {ds}: PR curves", note="SwitchHit's score: its posterior")
           for run in runs(data, ds)]
    return out or None


def comparison(data: ReportData, datasets: list[str]) -> list | None:
    (ds,) = datasets
    out = []
    for run in runs(data, ds):
        table, line = switchhit_report.switchhit_comparison(data.engine, run.decisions, _members(data, run),
                                                           run.techniques, with_metrics=True)
        out.append((f"SwitchHit {run.label} on {ds} vs its members (McNemar: first = switchhit)", table,
                    f"{line}. Settings: {run.settings}."))
    return out or None


ENTRIES = [
    Entry("switch-pattern", "switchhit", "the technique SwitchHit chose per query (switchhit_decisions)", pattern),
    Entry("switch-share", "switchhit", "share of queries per technique of a SwitchHit run", share),
    Entry("switchhit-correct", "switchhit", "correct queries of SwitchHit vs its members", correct),
    Entry("switchhit-pr", "switchhit", "PR curves of SwitchHit (posterior) and its members", pr),
    Entry("switchhit-comparison", "switchhit", "SwitchHit vs each member: McNemar, AUC-PR, EP", comparison,
          kind="table"),
]
