"""Evaluation protocol: R@1 against the tolerance (frames) or radius (metres) of the GT, from the
protocol_sweep result table that `vpr metrics --sweep` writes (docs/methods.md §11)."""

from __future__ import annotations

import polars as pl

from .. import charts
from ..data import ReportData
from ..items import Entry

SECTION = ("protocol", "Evaluation protocol",
           "Published numbers differ more by protocol than by technique: R@1 of each technique recomputed from its "
           "stored top-5 lists for several tolerances (|matched frame - query frame| <= n) or radii (matched "
           "reference within r metres), independent of the GT the dataset was ingested with (docs/methods.md §11).")


def _sweep(data: ReportData, ds: str, protocol: str) -> pl.DataFrame | None:
    frame = data.rows("protocol_sweep", ds)
    if frame is None:
        return None
    frame = data.filter_techniques(frame.filter(pl.col("protocol") == protocol), "technique")
    return frame.sort("technique", "value") if frame.height else None


AXES = {"tolerance": ("Tolerance n (frames)", "within n frames of the query"),
        "radius": ("Radius (m)", "within the radius of the query")}


def r1_against(protocol: str):  # noqa: ANN201 - a chart builder
    """The builder of "R@1 against <protocol>" (None when the sweep was not run for the dataset)."""
    x_title, within = AXES[protocol]

    def build(data: ReportData, datasets: list[str]):  # noqa: ANN202 - an altair chart
        (ds,) = datasets
        frame = _sweep(data, ds, protocol)
        if frame is None:
            return None
        return charts.recall_sweep(frame, x_title=x_title, title=f"R@1 against {protocol} on {ds}",
                                   note=f"correct: the top-1 reference is {within}")

    return build


ENTRIES = [
    Entry("r1-vs-tolerance", "protocol", "R@1 against tolerance per technique (vpr metrics --sweep tolerance=...)",
          r1_against("tolerance")),
    Entry("r1-vs-radius", "protocol", "R@1 against radius per technique (vpr metrics --sweep radius=...)",
          r1_against("radius")),
]
