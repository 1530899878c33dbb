"""Techniques: the metrics table (docs/methods.md §1) and PR curves of every technique, per dataset."""

from __future__ import annotations

import polars as pl

from ...analytics import metrics
from .. import charts
from ..data import ReportData
from ..items import Entry

SECTION = ("techniques", "Techniques", "Each technique alone: the metrics of docs/methods.md §1 and its precision-recall curve "
           "(score = top-1 similarity).")


def metrics_table(data: ReportData, datasets: list[str]) -> tuple[str, pl.DataFrame] | None:
    """The technique_metrics result table (recall base 'all'), else the library's metrics."""
    (ds,) = datasets
    techs = data.techniques(ds)
    if not techs:
        return None
    stored = data.rows("technique_metrics", ds)
    if stored is not None and set(techs) <= set(stored.filter(pl.col("recall_base") == "all")["technique"]):
        frame = stored.filter(pl.col("recall_base") == "all", pl.col("technique").is_in(techs))
        frame = frame.select(metrics.TECHNIQUE_COLUMNS).sort("technique")
    else:
        frame = metrics.technique_metrics(data.engine, ds, techs)
    return f"Metrics of each technique on {ds}", frame


def pr_curves(data: ReportData, datasets: list[str]):  # noqa: ANN201 - an altair chart
    (ds,) = datasets
    techs = data.techniques(ds)
    if not techs:
        return None
    points = metrics.pr_curve_points(data.engine, metrics.technique_outcomes(data.engine, ds, techs))
    return charts.pr_curves(points, f"PR curves of the techniques on {ds}")


ENTRIES = [
    Entry("pr-curves", "techniques", "PR curve of each technique", pr_curves),
    Entry("metrics-table", "techniques", "Metrics per technique (docs/methods.md §1)", metrics_table, kind="table"),
]
