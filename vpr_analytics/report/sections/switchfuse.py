"""SwitchFuse (thesis chapter 5, figs. 5.4-5.7, 5.9): correct counts and PR curves of SwitchFuse
vs SwitchHit per unit and on the union, MPF, fuse-all and the techniques; the rescue counts."""

from __future__ import annotations

import json

import polars as pl

from ...analytics import fusion, metrics, significance, switchhit_report
from ...schema import all_schemas
from .. import charts
from ..data import ReportData
from ..items import Entry

SECTION = ("switchfuse", "SwitchFuse",
           "Each unit picks one technique per query with SwitchHit; the picks are fused by summing min-max "
           "normalised similarities (docs/methods.md §5). Compared with SwitchHit, MPF (best 3 of the training folds fused), "
           "fusing all the units' techniques, and each technique alone.")
ENSEMBLES = ("switchfuse", "mpf", "fuse_all", "switchhit_union")
OUTCOMES_TABLE = "switchfuse_outcomes"  # per system and query, when the analysis stores it


def _summary(data: ReportData, ds: str) -> pl.DataFrame | None:
    return data.rows("switchfuse_summary", ds)


def _settings(summary: pl.DataFrame) -> str:
    params = json.loads(summary["params"][0])
    units = "; ".join(f"{k}: {', '.join(v)}" for k, v in params.get("units", {}).items())
    keys = ("threshold", "folds", "order", "mpf_size")
    return ", ".join(f"{k} {params[k]}" for k in keys if k in params) + (f"; units {units}" if units else "")


def correct(data: ReportData, datasets: list[str]):  # noqa: ANN201
    (ds,) = datasets
    summary = _summary(data, ds)
    if summary is None:
        return None
    ensembles = [s for s in summary["system"] if s in ENSEMBLES or s.startswith("switchhit_")]
    return charts.correct_counts(summary, f"SwitchFuse on {ds}: correct queries per system", highlight=ensembles,
                                 note=_settings(summary))


def pr(data: ReportData, datasets: list[str]):  # noqa: ANN201
    """All systems' curves from the per-system outcomes table when stored, else SwitchFuse's
    (its fused score) and the techniques' (top-1 score)."""
    (ds,) = datasets
    summary = _summary(data, ds)
    decisions = data.rows("switchfuse_decisions", ds)
    if summary is None or decisions is None:
        return None
    note = None
    if OUTCOMES_TABLE in all_schemas() and data.rows(OUTCOMES_TABLE, ds) is not None:
        outcomes = data.rows(OUTCOMES_TABLE, ds).select("system", "query_id", "correct", "score")  # type: ignore[union-attr]
    else:
        techniques = [s for s in summary["system"] if s not in ENSEMBLES and not s.startswith("switchhit_")]
        fused = decisions.select(pl.lit("switchfuse").alias("system"), pl.col("query_id").cast(pl.Int64), "correct",
                                 pl.col("fused_score").cast(pl.Float64).alias("score"))
        alone = switchhit_report.member_outcomes(data.engine, ds, techniques).select(
            "system", pl.col("query_id").cast(pl.Int64), "correct", pl.col("score").cast(pl.Float64))
        outcomes = pl.concat([fused, alone])
        note = "the lake stores per-query scores of SwitchFuse and the techniques only; other systems: see the table"
    points = metrics.pr_curve_points(data.engine, outcomes)
    techniques = [s for s in summary["system"] if s not in ENSEMBLES and not s.startswith("switchhit_")]
    return charts.pr_curves(points, f"SwitchFuse on {ds}: PR curves", note=note or "dashed: the techniques alone",
                            dashed=techniques)


def summary_table(data: ReportData, datasets: list[str]) -> tuple[str, pl.DataFrame, str] | None:
    (ds,) = datasets
    summary = _summary(data, ds)
    if summary is None:
        return None
    frame = significance.with_wilson(summary.drop("accuracy_low", "accuracy_high", strict=False))
    frame = frame.select("system", "n_queries", "n_correct", "accuracy", "accuracy_low", "accuracy_high", "auc_pr",
                         "pr0", "rp100", "ep", "f1_max")
    return f"SwitchFuse on {ds}: every system", frame, _settings(summary)


def rescue(data: ReportData, datasets: list[str]):  # noqa: ANN201
    (ds,) = datasets
    decisions = data.rows("switchfuse_decisions", ds)
    if decisions is None:
        return None
    counts = fusion.rescue_counts(decisions.select(pl.col("rescue_status").alias("status")))
    return charts.rescue_counts(counts.rename({"status": "kind"}), f"SwitchFuse on {ds}: rescued and lost queries",
                                note="rescued: every selected technique wrong alone, fusion right; "
                                     "lost: fusion wrong although a selected technique is right")


ENTRIES = [
    Entry("switchfuse-correct", "switchfuse", "correct queries of SwitchFuse and the systems it is compared with",
          correct),
    Entry("switchfuse-pr", "switchfuse", "PR curves of SwitchFuse and the techniques", pr),
    Entry("switchfuse-table", "switchfuse", "metrics of every system of the SwitchFuse run", summary_table,
          kind="table"),
    Entry("rescue-counts", "switchfuse", "queries the fusion rescued and lost (thesis fig. 5.9)", rescue),
]
