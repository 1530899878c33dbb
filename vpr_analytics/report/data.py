"""The report's only access to results: the lake's result tables.

The rule: the report reads only stored results. A section shows rows of the result tables
the analyses wrote (technique_metrics, pr_curves, switchfuse_pr_curves, complementarity_pairs,
complementarity_bounds, oracle_subsets, protocol_sweep, switchhit_runs/_decisions/_systems,
switchfuse_*, vote_summary/_decisions/_pairs, leaderboard), or pure display transforms of
them (filters, joins, pivots, sorting, thinning, a pair's mirror image); it never calls
into vpr_analytics.analytics to compute a statistic, and imports nothing callable from it
(tests/test_report.py checks both). So the report is what the commands printed, however
it was built, and building it costs reading. What an analysis wants shown, it stores
(vpr_analytics/runs/). When a table is absent, the chart or table that needs it is left
out; when a stored result is older than what it summarises (the leaderboard), the section
says which command brings it up to date.
"""

from __future__ import annotations

from typing import Any

import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..lake import Lake
from ..schema import all_schemas


class ReportData:
    """The result tables of the datasets of one report, read once each."""

    def __init__(self, engine: Engine, lake: Lake, datasets: list[str], techniques: list[str] | None = None):
        self.engine = engine
        self.lake = lake
        self.datasets = datasets
        self.selected = techniques
        self._cache: dict[tuple[str, str], pl.DataFrame] = {}
        self.notes: list[str] = []  # what the reader should know: results not stored, or out of date

    def note(self, text: str) -> None:
        if text not in self.notes:
            self.notes.append(text)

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

    def rows(self, table: str, dataset: str, **equal: Any) -> pl.DataFrame | None:
        """The table's rows for `dataset` (and the column values `equal`), or None when there are none."""
        if not self.has(table, dataset):
            return None
        frame = self.table(table, dataset)
        for column, value in equal.items():
            frame = frame.filter(pl.col(column) == value)
        return frame if frame.height else None

    def curves(self, dataset: str, family: str, run: str | None = None) -> pl.DataFrame | None:
        """Stored PR curve points (system, threshold, precision, recall, in curve order) of a
        family's run (of every run of the family when `run` is None), or None."""
        equal = {"family": family} if run is None else {"family": family, "run": run}
        frame = self.rows("pr_curves", dataset, **equal)
        if frame is None:
            return None
        return frame.sort("system", "point").select("system", "threshold", "precision", "recall")

    def stored_runs(self, dataset: str) -> pl.DataFrame:
        """(family, system, run_id) of every system whose per-query outcomes the lake holds
        (the view system_outcomes): what a stored leaderboard should list."""
        return self.engine.query("SELECT DISTINCT family, system, coalesce(run_id, '') AS run_id FROM system_outcomes "
                                 "WHERE dataset = $dataset", {"dataset": dataset})

    def filter_techniques(self, frame: pl.DataFrame, *columns: str) -> pl.DataFrame:
        """Rows whose `columns` all name selected techniques (no-op without --techniques)."""
        if self.selected is None:
            return frame
        for col in columns:
            frame = frame.filter(pl.col(col).is_in(self.selected))
        return frame
