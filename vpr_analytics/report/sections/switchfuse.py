"""SwitchFuse (thesis chapter 5, figs. 5.4-5.7, 5.9): correct counts and PR curves of SwitchFuse
vs SwitchHit per unit and on the union, MPF, fuse-all and the techniques; the rescue counts;
all as `vpr switchfuse` stored them (switchfuse_summary, switchfuse_pr_curves, switchfuse_rescue)."""

from __future__ import annotations

import json

import polars as pl

from ...analytics.fusion import RESCUE_STATUSES
from .. import charts
from ..data import ReportData
from ..items import Entry

SECTION = ("switchfuse", "SwitchFuse",
           "Each unit picks one technique per query with SwitchHit; the picks are fused by summing min-max "
           "normalised similarities (docs/methods.md §5). Compared with SwitchHit, MPF (best 3 of the training folds fused), "
           "fusing all the units' techniques, and each technique alone.")
ENSEMBLES = ("switchfuse", "mpf", "fuse_all", "switchhit_union")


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


def _techniques(summary: pl.DataFrame) -> list[str]:
    return [s for s in summary["system"] if s not in ENSEMBLES and not s.startswith("switchhit_")]


def pr(data: ReportData, datasets: list[str]):  # noqa: ANN201
    """Every system's curve, as the run stored them (switchfuse_pr_curves)."""
    (ds,) = datasets
    summary = _summary(data, ds)
    points = data.rows("switchfuse_pr_curves", ds)
    if summary is None or points is None:
        return None
    points = points.sort("system", "point").select("system", "threshold", "precision", "recall")
    return charts.pr_curves(points, f"SwitchFuse on {ds}: PR curves", note="dashed: the techniques alone",
                            dashed=_techniques(summary))


def summary_table(data: ReportData, datasets: list[str]) -> tuple[str, pl.DataFrame, str] | None:
    (ds,) = datasets
    summary = _summary(data, ds)
    if summary is None:
        return None
    frame = summary.select("system", "n_queries", "n_correct", "accuracy", "accuracy_low", "accuracy_high", "auc_pr",
                           "pr0", "rp100", "ep", "f1_max")
    return f"SwitchFuse on {ds}: every system", frame, _settings(summary)


def rescue(data: ReportData, datasets: list[str]):  # noqa: ANN201
    (ds,) = datasets
    counts = data.rows("switchfuse_rescue", ds)
    if counts is None:
        return None
    order = {status: i for i, status in enumerate(RESCUE_STATUSES)}
    counts = counts.sort(pl.col("status").replace_strict(order, default=len(order))).select("status", "n_queries",
                                                                                            "share")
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
