"""Techniques: the metrics table (docs/methods.md §1) and PR curves of every technique, per dataset,
as `vpr metrics` stored them (technique_metrics, pr_curves)."""

from __future__ import annotations

import polars as pl

from ...analytics.metrics import TECHNIQUE_COLUMNS
from ...results import technique_curves_run
from ...settings import MetricsSettings
from .. import charts
from ..data import ReportData
from ..items import Entry

SECTION = ("techniques", "Techniques", "Each technique alone: the metrics of docs/methods.md §1 and its precision-recall curve "
           "(score = top-1 similarity).")
RECALL_BASE = MetricsSettings.recall_base  # the report shows the default recall base


def _missing(data: ReportData, ds: str, stored: list[str]) -> None:
    absent = [t for t in data.techniques(ds) if t not in stored]
    if absent:
        data.note(f"{ds}: no stored metrics for {', '.join(absent)}: run `vpr metrics -d {ds}` (or `vpr pipeline`)")


def metrics_table(data: ReportData, datasets: list[str]) -> tuple[str, pl.DataFrame] | None:
    """The technique_metrics result table (the default recall base)."""
    (ds,) = datasets
    stored = data.rows("technique_metrics", ds, recall_base=RECALL_BASE)
    if stored is None:
        if data.techniques(ds):
            _missing(data, ds, [])
        return None
    _missing(data, ds, stored["technique"].to_list())
    frame = stored.filter(pl.col("technique").is_in(data.techniques(ds))).select(TECHNIQUE_COLUMNS).sort("technique")
    return (f"Metrics of each technique on {ds}", frame) if frame.height else None


def pr_curves(data: ReportData, datasets: list[str]):  # noqa: ANN201 - an altair chart
    (ds,) = datasets
    points = data.curves(ds, "technique", technique_curves_run(RECALL_BASE))
    if points is None:
        return None
    points = points.filter(pl.col("system").is_in(data.techniques(ds)))
    return charts.pr_curves(points, f"PR curves of the techniques on {ds}") if points.height else None


ENTRIES = [
    Entry("pr-curves", "techniques", "PR curve of each technique (pr_curves, written by vpr metrics)", pr_curves),
    Entry("metrics-table", "techniques", "Metrics per technique (docs/methods.md §1)", metrics_table, kind="table"),
]
