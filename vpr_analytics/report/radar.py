"""Radar charts (altair has none): polar geometry laid out in polars, drawn as layered lines,
points and text on a square x/y plane with hidden axes, one panel per facet value.

`radar_geometry` only places given values on spokes (display geometry); the values
themselves come from the analytics (bounds of C_BA, correct counts per voting scheme).
"""

from __future__ import annotations

import math

import altair as alt
import polars as pl

from .marks import compact, encode_tooltip, titled

RINGS = (0.25, 0.5, 0.75, 1.0)
LABEL_RADIUS = 1.18
SERIES = "series"


def _xy(radius: float, index: int, n_axes: int) -> tuple[float, float]:
    """Spoke `index` of `n_axes`, clockwise from the top, at `radius`."""
    angle = 2 * math.pi * index / n_axes
    return radius * math.sin(angle), radius * math.cos(angle)


def radial_floor(lowest: float, top: float) -> float:
    """A round value below `lowest` for a radar's centre, so that values close to `top` (e.g. 98
    and 102 of 111 correct queries) land visibly apart: a quarter of the span (at least one
    step) below the lowest value, rounded down to a step of 5, 10 or 100; never below 0."""
    span = max(top - lowest, 0.0)
    step = 5.0 if top <= 200 else 10.0 if top <= 2000 else 100.0
    return max(0.0, math.floor((lowest - max(0.25 * span, step)) / step) * step)


def radar_geometry(frame: pl.DataFrame, *, panel: str, axis: str, series: str, value: str,
                   max_value: float | dict[str, float], min_value: float | dict[str, float] = 0.0) -> pl.DataFrame:
    """Rows (panel, kind, path, order, axis, series, value, x, y) for every ring, ring label,
    spoke, spoke label and series polygon of every panel. `max_value` (one number, or one per
    panel) is the outer ring, `min_value` the centre; a value sits at (value - min) / (max -
    min) of the radius (clipped to [0, 1])."""
    rows: list[dict[str, object]] = []
    for (panel_value,), part in frame.sort(panel).group_by([panel], maintain_order=True):
        axes = part[axis].unique(maintain_order=True).to_list()
        n = len(axes)
        top = max_value[panel_value] if isinstance(max_value, dict) else max_value
        top = top if top and top > 0 else 1.0
        low = min_value[panel_value] if isinstance(min_value, dict) else min_value
        low = low if low is not None and 0 <= low < top else 0.0
        for ring in RINGS:
            for i in range(n + 1):
                x, y = _xy(ring, i % n, n)
                rows.append(dict(panel=panel_value, kind="ring", path=f"ring{ring}", order=i, axis="",
                                 series="", value=low + ring * (top - low), x=x, y=y))
            x, y = _xy(ring, 0, n)
            rows.append(dict(panel=panel_value, kind="ringlabel", path="", order=0, axis="", series="",
                             value=low + ring * (top - low), x=x + 0.04, y=y))
        for i, name in enumerate(axes):
            for order, radius in enumerate((0.0, 1.0)):
                x, y = _xy(radius, i, n)
                rows.append(dict(panel=panel_value, kind="spoke", path=f"spoke{i}", order=order, axis=name,
                                 series="", value=None, x=x, y=y))
            x, y = _xy(LABEL_RADIUS, i, n)
            rows.append(dict(panel=panel_value, kind="label", path="", order=0, axis=name, series="",
                             value=None, x=x, y=y))
        position = {name: i for i, name in enumerate(axes)}
        for (series_value,), line in part.group_by([series], maintain_order=True):
            line = line.with_columns(pl.col(axis).replace_strict(position, return_dtype=pl.Int64).alias("_i")).sort("_i")
            points = list(line.select(axis, "_i", value).iter_rows())
            for order, (name, i, v) in enumerate([*points, points[0]] if len(points) > 2 else points):
                undefined = v is None or (isinstance(v, float) and math.isnan(v))
                radius = 0.0 if undefined else min(max((float(v) - low) / (top - low), 0.0), 1.0)
                x, y = _xy(radius, i, n)
                rows.append(dict(panel=panel_value, kind=SERIES, path=f"s:{series_value}", order=order, axis=name,
                                 series=str(series_value), value=v, x=x, y=y))
    return pl.DataFrame(rows, schema={"panel": pl.String, "kind": pl.String, "path": pl.String, "order": pl.Int64,
                                      "axis": pl.String, "series": pl.String, "value": pl.Float64,
                                      "x": pl.Float64, "y": pl.Float64})


def radar(geometry: pl.DataFrame, *, title: str, panel_title: str, axis_title: str, series_title: str,
          value_title: str, value_format: str = ".3f", note: str | None = None, columns: int = 3,
          size: int = 220) -> alt.FacetChart:
    """Draw `radar_geometry` output: grey rings and spokes, labelled spokes, one coloured polygon
    per series with tooltips on its vertices, one panel per `panel` value."""
    domain = alt.Scale(domain=[-1.45, 1.45], nice=False, zero=False)
    x = alt.X("x:Q", title=axis_title, axis=None, scale=domain)
    y = alt.Y("y:Q", title=value_title, axis=None, scale=domain)
    base = alt.Chart().encode(x=x, y=y)
    grid = base.transform_filter("datum.kind == 'ring' || datum.kind == 'spoke'").mark_line(
        color="#cccccc", strokeWidth=0.8).encode(detail="path:N", order="order:Q")
    labels = base.transform_filter("datum.kind == 'label'").mark_text(fontSize=9, color="#444").encode(
        text=alt.Text("axis:N"), tooltip=encode_tooltip(("axis", "nominal", axis_title)))
    ring_labels = base.transform_filter("datum.kind == 'ringlabel'").mark_text(
        fontSize=8, color="#888", align="left", baseline="bottom").encode(
        text=alt.Text("value:Q", format=value_format), tooltip=encode_tooltip(("value", "quantitative", value_title,
                                                                               value_format)))
    lines = base.transform_filter(f"datum.kind == '{SERIES}'").mark_line(strokeWidth=1.8, opacity=0.85).encode(
        color=alt.Color("series:N", title=series_title), detail="path:N", order="order:Q")
    tips = encode_tooltip(("panel", "nominal", panel_title), ("series", "nominal", series_title),
                          ("axis", "nominal", axis_title), ("value", "quantitative", value_title, value_format))
    points = base.transform_filter(f"datum.kind == '{SERIES}'").mark_point(filled=True, size=30).encode(
        color=alt.Color("series:N", title=series_title), tooltip=tips)
    return (
        alt.layer(grid, lines, points, labels, ring_labels, data=compact(geometry))
        .properties(width=size, height=size)
        .facet(facet=alt.Facet("panel:N", title=panel_title), columns=columns)
        .properties(title=titled(title, note))
        .configure_view(stroke=None)
    )
