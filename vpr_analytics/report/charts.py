"""Chart builders: one small function per chart, each taking a tidy frame and returning an
altair chart with a title, labelled axes and tooltips. They display; they never compute a
statistic (the frames come from the analytics library or the lake's result tables).
"""

from __future__ import annotations

from typing import Any

import altair as alt
import numpy as np
import polars as pl

from .marks import CORRECT_COLORS, HEIGHT, WIDTH, compact, encode_tooltip, thin_curves, titled


def precision_floor(points: pl.DataFrame, step: float = 0.05) -> float:
    """Lower end of a PR chart's precision axis: the lowest precision drawn, rounded down to
    `step` (0 when the curves go that low), so curves that stay high are not squashed."""
    lowest = points["precision"].drop_nulls().drop_nans().min() if points.height else None
    if lowest is None:
        return 0.0
    return max(0.0, float(np.floor(float(lowest) / step) * step))  # type: ignore[arg-type]


def pr_curves(points: pl.DataFrame, title: str, note: str | None = None,
              dashed: list[str] | None = None) -> alt.Chart:
    """Precision-recall curves, one line per system (columns system, recall, precision, threshold).

    The precision axis starts at `precision_floor` (said in the subtitle when above 0); more
    than 10 systems get a 20-colour palette; systems in `dashed` (e.g. techniques beside
    ensembles) are drawn dashed."""
    shown, thin_note = thin_curves(points, "system", ["recall", "precision"])
    floor = precision_floor(shown)
    n_systems = shown["system"].n_unique()
    palette = alt.Scale(scheme="tableau20") if n_systems > 10 else alt.Scale(scheme="tableau10")
    dashed = dashed or []
    frame = shown.with_columns(pl.when(pl.col("system").is_in(dashed)).then(pl.lit("technique"))
                               .otherwise(pl.lit("ensemble")).alias("kind"))
    encoding: dict[str, Any] = {}
    if dashed:
        encoding["strokeDash"] = alt.StrokeDash("kind:N", title="Line", scale=alt.Scale(
            domain=["ensemble", "technique"], range=[[1, 0], [5, 3]]))
    zoom = f"precision axis from {floor:.2f}" if floor > 0 else None
    return (
        alt.Chart(compact(frame))
        .mark_line(interpolate="step-after", point=False, strokeWidth=1.6)
        .encode(
            x=alt.X("recall:Q", title="Recall", scale=alt.Scale(domain=[0, 1])),
            y=alt.Y("precision:Q", title="Precision", scale=alt.Scale(domain=[floor, 1], clamp=True)),
            color=alt.Color("system:N", title="System", scale=palette),
            order=alt.Order("recall:Q"),
            tooltip=encode_tooltip(("system", "nominal", "System"), ("recall", "quantitative", "Recall", ".3f"),
                                   ("precision", "quantitative", "Precision", ".3f"),
                                   ("threshold", "quantitative", "Threshold", ".4g")),
            **encoding,
        )
        .properties(title=titled(title, note, thin_note, zoom), width=WIDTH, height=HEIGHT)
    )


def correct_counts(summary: pl.DataFrame, title: str, highlight: list[str] | None = None,
                   note: str | None = None) -> alt.Chart:
    """Bars of correct queries per system (columns system, n_correct, accuracy), `highlight` in colour."""
    highlight = highlight or []
    frame = summary.select("system", "n_correct", "accuracy").with_columns(
        pl.when(pl.col("system").is_in(highlight)).then(pl.lit("ensemble")).otherwise(pl.lit("technique")).alias("kind"))
    return (
        alt.Chart(compact(frame))
        .mark_bar()
        .encode(
            x=alt.X("n_correct:Q", title="Correct queries"),
            y=alt.Y("system:N", title="System", sort="-x"),
            color=alt.Color("kind:N", title="System", scale=alt.Scale(domain=["ensemble", "technique"],
                            range=["#e07a1f", "#6c8ebf"])),
            tooltip=encode_tooltip(("system", "nominal", "System"), ("n_correct", "quantitative", "Correct"),
                                   ("accuracy", "quantitative", "Accuracy", ".3f")),
        )
        .properties(title=titled(title, note), width=WIDTH)
    )


def share_chosen(summary: pl.DataFrame, title: str, note: str | None = None) -> alt.Chart:
    """Share of queries answered by each technique (columns system, share_chosen)."""
    return (
        alt.Chart(compact(summary.select("system", "share_chosen")))
        .mark_bar()
        .encode(
            x=alt.X("share_chosen:Q", title="Share of queries answered", axis=alt.Axis(format="%")),
            y=alt.Y("system:N", title="Technique", sort="-x"),
            tooltip=encode_tooltip(("system", "nominal", "Technique"),
                                   ("share_chosen", "quantitative", "Share", ".1%")),
        )
        .properties(title=titled(title, note), width=WIDTH)
    )


def heatmap(frame: pl.DataFrame, *, row: str, col: str, value: str, title: str, row_title: str,
            col_title: str, value_title: str, diverging: bool = False, extra_tooltip: list[tuple[str, str, str]] | None = None,
            fmt: str = ".2f", note: str | None = None) -> Any:
    """A labelled heat map of `value` over `row` x `col` (e.g. C_BA, McNemar Z)."""
    scale = alt.Scale(scheme="redblue", domainMid=0, reverse=True) if diverging else alt.Scale(scheme="blues")
    values = frame[value].drop_nulls().drop_nans() if frame[value].dtype.is_float() else frame[value].drop_nulls()
    top = float(values.abs().max() or 0.0) if values.len() else 0.0  # type: ignore[arg-type]
    # label contrast: white text on the darkest third of the colour range
    dark = f"abs(datum['{value}']) > {0.66 * top}" if diverging else f"datum['{value}'] > {0.66 * top}"
    tips = encode_tooltip((row, "nominal", row_title), (col, "nominal", col_title),
                          (value, "quantitative", value_title, fmt), *(extra_tooltip or []))
    keep = list(dict.fromkeys([row, col, value, *(t[0] for t in extra_tooltip or [])]))
    base = alt.Chart(compact(frame.select(keep))).encode(
        x=alt.X(f"{col}:N", title=col_title, axis=alt.Axis(labelAngle=-40)),
        y=alt.Y(f"{row}:N", title=row_title),
    )
    cells = base.mark_rect().encode(color=alt.Color(f"{value}:Q", title=value_title, scale=scale), tooltip=tips)
    labels = base.mark_text(fontSize=9).encode(
        text=alt.Text(f"{value}:Q", format=fmt),
        color=alt.condition(dark, alt.value("white"), alt.value("#222")),
        tooltip=tips,
    )
    cell = 34  # pixels per cell: room for a label like -0.63
    layered = alt.layer(cells, labels)
    return layered.properties(title=titled(title, note), width=max(cell * frame[col].n_unique(), 160),
                              height=max(cell * frame[row].n_unique(), 160))


def grouped_bars(frame: pl.DataFrame, *, facet: str, x: str, offset: str, value: str, title: str,
                 facet_title: str, x_title: str, offset_title: str, value_title: str,
                 note: str | None = None, columns: int = 3) -> alt.FacetChart:
    """Bars of `value` per `x`, grouped by `offset` (e.g. dataset), one panel per `facet` value."""
    return (
        alt.Chart(compact(frame))
        .mark_bar()
        .encode(
            x=alt.X(f"{x}:N", title=x_title, axis=alt.Axis(labelAngle=-40)),
            xOffset=alt.XOffset(f"{offset}:N"),
            y=alt.Y(f"{value}:Q", title=value_title),
            color=alt.Color(f"{offset}:N", title=offset_title),
            tooltip=encode_tooltip((facet, "nominal", facet_title), (x, "nominal", x_title),
                                   (offset, "nominal", offset_title), (value, "quantitative", value_title, ".3f")),
        )
        .properties(width=220, height=150)
        .facet(facet=alt.Facet(f"{facet}:N", title=facet_title), columns=columns)
        .resolve_scale(x="independent", xOffset="independent")
        .properties(title=titled(title, note))
    )


def subset_gains(frame: pl.DataFrame, title: str, note: str | None = None) -> alt.Chart:
    """Best oracle subset per size as stacked bars of each member's marginal gain, so a bar's
    height is the subset's oracle accuracy (columns size, subset, technique, gain, step,
    oracle_accuracy, method)."""
    return (
        alt.Chart(compact(frame))
        .mark_bar()
        .encode(
            x=alt.X("size:O", title="Subset size k", axis=alt.Axis(labelAngle=0)),
            y=alt.Y("gain:Q", title="Oracle accuracy (stacked gains)", stack="zero", scale=alt.Scale(domain=[0, 1])),
            color=alt.Color("technique:N", title="Member"),
            order=alt.Order("step:Q"),
            tooltip=encode_tooltip(("size", "ordinal", "k"), ("subset", "nominal", "Best subset"),
                                   ("technique", "nominal", "Member"), ("gain", "quantitative", "Accuracy added", ".3f"),
                                   ("oracle_accuracy", "quantitative", "Oracle accuracy", ".3f"),
                                   ("method", "nominal", "Search")),
        )
        .properties(title=titled(title, note), width=WIDTH, height=HEIGHT)
    )


def rescue_counts(frame: pl.DataFrame, title: str, note: str | None = None) -> alt.Chart:
    """Queries the fusion rescued (every selected technique wrong, fusion right) and the reverse
    (columns kind, n_queries)."""
    return (
        alt.Chart(compact(frame))
        .mark_bar()
        .encode(
            x=alt.X("n_queries:Q", title="Queries"),
            y=alt.Y("kind:N", title="Case"),
            color=alt.Color("kind:N", title="Case", legend=None),
            tooltip=encode_tooltip(("kind", "nominal", "Case"), ("n_queries", "quantitative", "Queries")),
        )
        .properties(title=titled(title, note), width=WIDTH)
    )


def correct_strip(frame: pl.DataFrame, *, x: str, x_title: str, y: str, y_title: str, title: str,
                  note: str | None = None) -> alt.Chart:
    """One tick per item along `x` at its `y` category, coloured by `correct` (switching pattern)."""
    return (
        alt.Chart(compact(frame.select(x, y, "correct", "n_switches")))
        .mark_tick(thickness=2, size=14)
        .encode(
            x=alt.X(f"{x}:Q", title=x_title),
            y=alt.Y(f"{y}:N", title=y_title),
            color=alt.Color("correct:N", title="Correct", scale=CORRECT_COLORS),
            tooltip=encode_tooltip((x, "quantitative", x_title), (y, "nominal", y_title),
                                   ("correct", "nominal", "Correct"), ("n_switches", "quantitative", "Switches")),
        )
        .properties(title=titled(title, note), width=2 * WIDTH, height=max(30 * frame[y].n_unique(), 90))
    )


def block_strip(frame: pl.DataFrame, *, y_title: str, title: str, note: str) -> alt.Chart:
    """Aggregated switching pattern: per block of queries (block_start, block_end) and technique,
    the share of the block's queries it answered (columns block_start, block_end, chosen, share, n)."""
    return (
        alt.Chart(compact(frame))
        .mark_rect()
        .encode(
            x=alt.X("block_start:Q", title="Query id (block start)"),
            x2="block_end:Q",
            y=alt.Y("chosen:N", title=y_title),
            color=alt.Color("share:Q", title="Share of block", scale=alt.Scale(scheme="blues")),
            tooltip=encode_tooltip(("block_start", "quantitative", "First query"), ("block_end", "quantitative", "Last query"),
                                   ("chosen", "nominal", y_title), ("n", "quantitative", "Queries"),
                                   ("share", "quantitative", "Share", ".1%")),
        )
        .properties(title=titled(title, note), width=2 * WIDTH, height=max(30 * frame["chosen"].n_unique(), 90))
    )


def recall_sweep(frame: pl.DataFrame, *, x_title: str, title: str, note: str | None = None) -> alt.Chart:
    """R@1 of each technique against a protocol value (columns technique, value, r_at_1, r_at_5)."""
    return (
        alt.Chart(compact(frame.select("technique", "value", "r_at_1", "r_at_5")))
        .mark_line(point=True, strokeWidth=1.6)
        .encode(
            x=alt.X("value:Q", title=x_title),
            y=alt.Y("r_at_1:Q", title="R@1", scale=alt.Scale(domain=[0, 1])),
            color=alt.Color("technique:N", title="Technique"),
            order=alt.Order("value:Q"),
            tooltip=encode_tooltip(("technique", "nominal", "Technique"), ("value", "quantitative", x_title),
                                   ("r_at_1", "quantitative", "R@1", ".3f"), ("r_at_5", "quantitative", "R@5", ".3f")),
        )
        .properties(title=titled(title, note), width=WIDTH, height=HEIGHT)
    )
FAMILY_COLORS = {"technique": "#7f7f7f", "switchhit": "#e07a1f", "switchfuse": "#8e5ea2", "fusion": "#2a9d55",
                 "voting": "#3b6fb6"}
EXTRA_COLORS = ["#c0392b", "#16a085", "#b8860b", "#5d6d7e", "#d35400"]


def family_scale(families: list[str]) -> alt.Scale:
    """One colour per system family, the same in every chart (unknown families get spare colours)."""
    known = [f for f in FAMILY_COLORS if f in families]
    extra = sorted(f for f in set(families) if f not in FAMILY_COLORS)
    domain = known + extra
    colors = [FAMILY_COLORS[f] for f in known] + [EXTRA_COLORS[i % len(EXTRA_COLORS)] for i in range(len(extra))]
    return alt.Scale(domain=domain, range=colors)


def accuracy_intervals(frame: pl.DataFrame, title: str, note: str | None = None) -> Any:
    """Dot and whisker per system: accuracy with its 95 % interval, coloured by family, rows in
    the frame's order; the reference (column is_reference) drawn as a diamond with a dashed
    rule at its accuracy. Columns label, family, accuracy, accuracy_low, accuracy_high,
    n_correct, n_queries, cost, delta_queries, p_holm, significant, is_reference."""
    frame = frame.with_columns(pl.when(pl.col("is_reference")).then(pl.lit("best single technique"))
                               .otherwise(pl.lit("system")).alias("marker"))
    order = frame["label"].to_list()
    scale = family_scale(frame["family"].unique().to_list())
    y = alt.Y("label:N", title="System", sort=order, axis=alt.Axis(labelLimit=260))
    tips = encode_tooltip(("label", "nominal", "System"), ("family", "nominal", "Family"),
                          ("n_correct", "quantitative", "Correct"), ("n_queries", "quantitative", "Queries"),
                          ("accuracy", "quantitative", "Accuracy", ".4f"),
                          ("accuracy_low", "quantitative", "95 % low", ".4f"),
                          ("accuracy_high", "quantitative", "95 % high", ".4f"),
                          ("cost", "quantitative", "Techniques run per query", ".3g"),
                          ("delta_queries", "quantitative", "Queries vs best single"),
                          ("p_holm", "quantitative", "p_holm", ".3g"), ("significant", "nominal", "Significant"))
    base = alt.Chart(compact(frame))
    x_title = "Accuracy (95 % Wilson interval)"
    whiskers = base.mark_rule(strokeWidth=2).encode(
        x=alt.X("accuracy_low:Q", title=x_title, scale=alt.Scale(zero=False)),
        x2="accuracy_high:Q", y=y, color=alt.Color("family:N", title="Family", scale=scale), tooltip=tips)
    dots = base.mark_point(filled=True, size=70, opacity=1).encode(
        x=alt.X("accuracy:Q", title=x_title), y=y, color=alt.Color("family:N", title="Family", scale=scale),
        shape=alt.Shape("marker:N", title="Marker",
                        scale=alt.Scale(domain=["best single technique", "system"], range=["diamond", "circle"])),
        tooltip=tips)
    best = frame.filter(pl.col("is_reference")).select("accuracy", "label")
    rule = alt.Chart(compact(best)).mark_rule(strokeDash=[4, 3], color="#444").encode(
        x=alt.X("accuracy:Q", title=x_title), tooltip=encode_tooltip(("label", "nominal", "Best single technique"),
                                               ("accuracy", "quantitative", "Accuracy", ".4f")))
    height = max(18 * frame.height, 120)
    return alt.layer(rule, whiskers, dots).properties(title=titled(title, note), width=WIDTH, height=height)


def reliability(frame: pl.DataFrame, title: str, note: str | None = None) -> Any:
    """Reliability diagram: per bin of calibrated p (columns series, mean_p, accuracy, n_bin), the
    observed accuracy against the mean p, marker area and label = the bin's count; the diagonal
    is perfect calibration."""
    data = compact(frame.select("series", "mean_p", "accuracy", "n_bin"))
    tips = encode_tooltip(("series", "nominal", "Technique"), ("mean_p", "quantitative", "Mean p", ".3f"),
                          ("accuracy", "quantitative", "Observed accuracy", ".3f"), ("n_bin", "quantitative", "Queries"))
    axis_x = alt.X("mean_p:Q", title="Calibrated p (bin mean)", scale=alt.Scale(domain=[0, 1]))
    axis_y = alt.Y("accuracy:Q", title="Observed accuracy", scale=alt.Scale(domain=[0, 1]))
    diagonal = alt.Chart(alt.Data(values=[{"mean_p": 0, "accuracy": 0}, {"mean_p": 1, "accuracy": 1}])).mark_line(
        strokeDash=[4, 4], color="#999").encode(x=axis_x, y=axis_y)
    base = alt.Chart(data).encode(x=axis_x, y=axis_y, color=alt.Color("series:N", title="Technique"), tooltip=tips)
    lines = base.mark_line(point=False, opacity=0.6)
    dots = base.mark_circle(opacity=0.8).encode(size=alt.Size("n_bin:Q", title="Queries in bin"))
    labels = base.mark_text(dy=-9, fontSize=9).encode(text="n_bin:Q")
    return alt.layer(diagonal, lines, dots, labels).properties(title=titled(title, note), width=WIDTH, height=HEIGHT)
