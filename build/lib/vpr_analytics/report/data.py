"""The report's only access to results: result tables of the lake and analytics library calls.

Nothing here computes a statistic; it reads what the analyses wrote, or asks the analytics
library (e.g. for PR curve points of stored per-query outcomes).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..lake import Lake
from ..schema import all_schemas


class ReportData:
    """Result tables and library calls for the datasets of one report."""

    def __init__(self, engine: Engine, lake: Lake, datasets: list[str], techniques: list[str] | None = None):
        self.engine = engine
        self.lake = lake
        self.datasets = datasets
        self.selected = techniques
        self._cache: dict[tuple[str, str], pl.DataFrame] = {}
        self._memo: dict[tuple[Any, ...], Any] = {}

    def memo(self, key: tuple[Any, ...], call: Callable[[], Any]) -> Any:
        """`call()` once per report for `key` (several charts show one library result)."""
        if key not in self._memo:
            self._memo[key] = call()
        return self._memo[key]

    def techniques(self, dataset: str) -> list[str]:
        """The dataset's techniques in the lake, restricted to the report's --techniques."""
        known = self.lake.partition_values("outcomes", "technique", dataset=dataset)
        return [t for t in known if self.selected is None or t in self.selected]

    def has(self, table: str, dataset: str) -> bool:
        """True when result table `table` is declared and holds a partition for `dataset`."""
        return table in all_schemas() and self.lake.has_partition(table, dataset=dataset)

    def table(self, table: str, dataset: str) -> pl.DataFrame:
        """Every row of `table` for `dataset` (empty frame when absent), cached per report."""
        if (table, dataset) not in self._cache:
            if table not in all_schemas():
                raise VprError(f"no table {table!r} is declared in data_schema/")
            frame = self.engine.query(f'SELECT * FROM "{table}" WHERE dataset = $dataset', {"dataset": dataset})
            self._cache[(table, dataset)] = frame
        return self._cache[(table, dataset)]

    def rows(self, table: str, dataset: str) -> pl.DataFrame | None:
        """The table's rows for `dataset`, or None when the analysis was not run."""
        if not self.has(table, dataset):
            return None
        frame = self.table(table, dataset)
        return frame if frame.height else None

    def filter_techniques(self, frame: pl.DataFrame, *columns: str) -> pl.DataFrame:
        """Rows whose `columns` all name selected techniques (no-op without --techniques)."""
        if self.selected is None:
            return frame
        for col in columns:
            frame = frame.filter(pl.col(col).is_in(self.selected))
        return frame
