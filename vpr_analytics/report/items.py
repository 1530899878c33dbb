"""What a report is made of: sections holding charts and tables, in display order."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import polars as pl


@dataclass
class ChartItem:
    """One chart: its registry name, the dataset(s) it shows, and the altair chart."""

    name: str
    datasets: list[str]
    chart: Any  # an altair top-level chart


@dataclass
class TableItem:
    """One table shown as HTML: a title, the frame, an optional note under it."""

    name: str
    datasets: list[str]
    title: str
    frame: pl.DataFrame
    note: str = ""


@dataclass
class Line:
    """One sentence of a text item; `attrs` become data-* attributes (what it states, for tests)."""

    text: str
    attrs: dict[str, str] = field(default_factory=dict)


@dataclass
class TextItem:
    """Sentences shown as a list under a heading (the report's findings)."""

    name: str
    datasets: list[str]
    title: str
    lines: list[Line]
    note: str = ""


Item = ChartItem | TableItem | TextItem


@dataclass
class Section:
    id: str
    title: str
    intro: str
    items: list[Item] = field(default_factory=list)


@dataclass(frozen=True)
class Entry:
    """A registered chart or table: `build(data, datasets)` returns the altair chart (or a
    TableItem's frame and title) or None when its inputs are not in the lake.

    `per_dataset` entries are built once per dataset; the others once for all datasets.
    """

    name: str
    section: str
    description: str
    build: Callable[..., Any]
    per_dataset: bool = True
    kind: str = "chart"  # or "table", or "text" (build returns (title, [Line, ...]))
