"""The aligned text table of `--format table`: fits the terminal, rounds for reading.

Floats are shown with 4 significant digits (CSV and JSON keep full precision); numbers are
right-aligned, text left-aligned, long text cut to MAX_CELL characters. An interval stored as
two columns `<x>_low`, `<x>_high` is shown as one, `<x>_95ci` = "[low, high]". A table wider
than the terminal first shortens its widest text columns (to MIN_TEXT characters at least),
then shows its first columns and names the ones it leaves out: `--wide` shows them all,
`--columns a,b,...` exactly those.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from typing import Any

import polars as pl

from ..display import format_value as display_value

MAX_CELL = 40
MIN_TEXT = 14
GAP = "  "
DEFAULT_WIDTH = 100  # when the output is not a terminal and $COLUMNS is not set


def terminal_width() -> int:
    """$COLUMNS, else the terminal's width, else DEFAULT_WIDTH (at least 40)."""
    return max(shutil.get_terminal_size((DEFAULT_WIDTH, 24)).columns, 40)


def format_value(value: Any) -> str:
    """One cell: floats to 4 significant digits, NaN, null, booleans and lists spelt out, text cut
    to MAX_CELL characters."""
    return display_value(value, max_chars=MAX_CELL)


@dataclass
class Rendered:
    text: str
    hidden: list[str]  # columns left out to fit the width


def _cut(text: str, width: int) -> str:
    return text if len(text) <= width else text[: width - 1] + "…"


def _merge_intervals(frame: pl.DataFrame) -> pl.DataFrame:
    """`<x>_low`, `<x>_high` side by side become one text column `<x>_95ci` (display only)."""
    cols = frame.columns
    for i, name in enumerate(cols[:-1]):
        if name.endswith("_low") and cols[i + 1] == name[: -len("_low")] + "_high":
            base = name[: -len("_low")]
            text = [f"[{format_value(lo)}, {format_value(hi)}]" if lo is not None and hi is not None else "null"
                    for lo, hi in zip(frame[name].to_list(), frame[cols[i + 1]].to_list(), strict=True)]
            merged = frame.with_columns(pl.Series(f"{base}_95ci", text, dtype=pl.String)).select(
                [*cols[:i], f"{base}_95ci", *cols[i + 2:]])
            return _merge_intervals(merged)
    return frame


def render(frame: pl.DataFrame, *, width: int | None = None, fit: bool = True) -> Rendered:
    """The frame as aligned text; with `fit`, text columns are shortened and then trailing
    columns left out until it fits `width` (the first column always stays)."""
    width = width or terminal_width()
    frame = _merge_intervals(frame)
    cells = {c: [format_value(v) for v in frame[c].to_list()] for c in frame.columns}
    numeric = {c: frame[c].dtype.is_numeric() or c.endswith("_95ci") for c in frame.columns}
    widths = {c: max([len(c), *(len(v) for v in cells[c])]) for c in frame.columns}

    def total(columns: list[str]) -> int:
        return sum(widths[c] for c in columns) + len(GAP) * (len(columns) - 1)

    if fit:
        while total(frame.columns) > width:
            text = [c for c in frame.columns if not numeric[c] and widths[c] > max(MIN_TEXT, len(c))]
            if not text:
                break
            widest = max(text, key=lambda c: widths[c])
            widths[widest] = max(MIN_TEXT, len(widest), widths[widest] - (total(frame.columns) - width))
            cells[widest] = [_cut(v, widths[widest]) for v in cells[widest]]
    shown: list[str] = []
    for c in frame.columns:
        if fit and shown and total([*shown, c]) > width:
            break
        shown.append(c)
    hidden = [c for c in frame.columns if c not in shown]

    def line(values: list[str]) -> str:
        return GAP.join(v.rjust(widths[c]) if numeric[c] else v.ljust(widths[c])
                        for c, v in zip(shown, values, strict=True)).rstrip()

    rows = [line(shown), line(["-" * widths[c] for c in shown])]
    rows += [line([cells[c][i] for c in shown]) for i in range(frame.height)]
    return Rendered("\n".join(rows), hidden)
