"""Display-side limits and helpers shared by the chart builders (they never compute statistics).

A chart that would draw more than `MAX_MARKS` marks is thinned or aggregated before it is
built, and says so in its subtitle, so a report of Nordland (3576 queries) stays responsive.
"""

from __future__ import annotations

from typing import Any

import altair as alt
import numpy as np
import polars as pl

MAX_MARKS = 5000
CURVE_POINTS = 200  # points per curve: about what a 420-pixel-wide line can show
SIG_FIGS = 5  # floats are shown rounded to this many significant digits, which keeps specs small
WIDTH = 420
HEIGHT = 280
CORRECT_COLORS = alt.Scale(domain=[True, False], range=["#2a9d55", "#d1495b"])


def titled(text: str, *notes: str | None) -> alt.TitleParams:
    """A chart title with the non-empty `notes` as subtitle lines (e.g. a sampling note)."""
    lines = [n for n in notes if n]
    return alt.TitleParams(text=text, subtitle=lines if lines else alt.Undefined, anchor="start")


def compact(frame: pl.DataFrame) -> pl.DataFrame:
    """Float columns rounded to SIG_FIGS significant digits (display only), NaN as null."""
    floats = [c for c, t in frame.schema.items() if t.is_float()]
    return frame.with_columns(pl.col(c).fill_nan(None).round_sig_figs(SIG_FIGS) for c in floats) if floats else frame


def thin_curves(frame: pl.DataFrame, group: str, order: list[str], per_curve: int = CURVE_POINTS,
                max_rows: int = MAX_MARKS) -> tuple[pl.DataFrame, str | None]:
    """Keep at most `per_curve` points per group (and `max_rows` in all), evenly along `order`.

    Each group keeps its first and last point and evenly spaced points in between (ranks
    along `order`), so a curve keeps its shape. Returns the frame and a note for the
    subtitle when points were dropped (None otherwise).
    """
    n_groups = max(frame[group].n_unique(), 1)
    per_group = max(min(per_curve, max_rows // n_groups), 2)
    if frame.is_empty() or frame.group_by(group).len()["len"].max() <= per_group:  # type: ignore[operator]
        return frame, None
    parts = []
    for part in frame.sort([group, *order]).partition_by(group, maintain_order=True):
        keep = np.unique(np.round(np.linspace(0, part.height - 1, min(per_group, part.height))).astype(np.int64))
        parts.append(part[keep])
    thinned = pl.concat(parts)
    note = f"{frame.height:,} curve points thinned to {thinned.height:,} (at most {per_group} per {group}) for display"
    return thinned, note


def query_blocks(n_queries: int, max_marks: int = MAX_MARKS, n_series: int = 1) -> int:
    """Queries per block so that `n_series` rows of blocks stay within `max_marks` (1 = no blocks)."""
    if n_queries * n_series <= max_marks:
        return 1
    return int(np.ceil(n_queries * n_series / max_marks))


def encode_tooltip(*fields: tuple[str, str, str] | tuple[str, str, str, str]) -> list[Any]:
    """Tooltips from (field, type, title[, format]) tuples."""
    out = []
    for spec in fields:
        field, kind, title = spec[:3]
        fmt = spec[3] if len(spec) > 3 else alt.Undefined  # type: ignore[misc]
        out.append(alt.Tooltip(field, type=kind, title=title, format=fmt))  # type: ignore[arg-type]
    return out
