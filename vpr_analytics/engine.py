"""Engine: the one place that runs SQL, over views named after the lake's tables."""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import duckdb
import polars as pl
import pyarrow as pa

from . import sqlfiles
from .errors import VprError
from .lake import MANIFEST, Manifest
from .schema import all_schemas
from .views import derived_views, view_sql

log = logging.getLogger("vpr_analytics.sql")


class SqlError(VprError):
    """A query failed; carries the statistic's name and the SQL text that failed."""

    def __init__(self, what: str, message: str, sql: str):
        super().__init__(f"{what} failed: {message}")
        self.sql = sql


class Engine:
    """Runs the named statistics of sql/ and ad hoc SQL against a lake.

    `engine.sql("metrics/pr_curve", dataset="spedtest")` returns a polars DataFrame;
    `engine.query("select ...")` runs ad hoc SQL. Values are always bound parameters.
    """

    def __init__(self, root: Path | str, *, threads: int | None = None):
        self.root = Path(root).resolve()
        self.con = duckdb.connect(":memory:")
        if threads:
            self.con.execute(f"SET threads = {int(threads)}")
        self.refresh()

    def refresh(self) -> None:
        """(Re)create one view per declared table over the lake's current snapshot, then the
        derived views of sql/views/ (system_outcomes, the *_latest views, ...)."""
        manifest = Manifest.read(self.root) if (self.root / MANIFEST).exists() else None
        statements = [(f"opening table {table.name} of lake {self.root}",
                       f'CREATE OR REPLACE VIEW "{table.name}" AS {view_sql(table, self.root, manifest)}')
                      for table in all_schemas().values()]
        statements += [(f"creating view {name}", f'CREATE OR REPLACE VIEW "{name}" AS {text}')
                       for name, text in derived_views()]
        for what, text in statements:
            try:
                self.con.execute(text)
            except duckdb.Error as exc:
                raise SqlError(what, str(exc).strip().splitlines()[0], text) from exc

    def restrict_to_lake(self) -> None:
        """From now on refuse SQL that reads or writes files outside the lake (users' ad hoc SQL)."""
        root = str(self.root).replace("'", "''") + "/"
        self.con.execute(f"SET allowed_directories = ['{root}']")
        self.con.execute("SET enable_external_access = false")

    def register(self, name: str, data: pl.DataFrame | pa.Table) -> None:
        """Expose an in-memory table to SQL under `name` (replacing any previous one). The name
        of a derived view (system_outcomes, ...) is refused: the frame would hide that view."""
        if name in {n for n, _ in derived_views()}:
            raise VprError(f"cannot register an in-memory table as {name!r}: that is the name of a derived view")
        arrow = data.to_arrow() if isinstance(data, pl.DataFrame) else data
        self.con.unregister(name) if name in self._registered() else None
        self.con.register(name, arrow)

    def _registered(self) -> set[str]:
        rows = self.con.execute("SELECT view_name FROM duckdb_views() WHERE temporary").fetchall()
        return {r[0] for r in rows}

    def _run(self, what: str, text: str, params: dict[str, Any] | None) -> pa.Table:
        start = time.perf_counter()
        try:
            relation = self.con.sql(text, params=params or None)
            # a statement without a result (SET, CREATE, an empty text) gives an empty table
            result = relation.to_arrow_table() if relation is not None else pa.table({})
        except duckdb.Error as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise SqlError(what, first, text) from exc
        log.debug("%s: %d rows in %.3fs\n%s", what, result.num_rows, time.perf_counter() - start, text)
        return result

    def arrow(self, name: str, **params: Any) -> pa.Table:
        """Run the statistic `name` (a file under sql/) with its declared parameters."""
        stat = sqlfiles.load(name)
        stat.check_params(params)
        return self._run(f"SQL statistic {name}", stat.text, params)

    def sql(self, name: str, **params: Any) -> pl.DataFrame:
        return _to_polars(self.arrow(name, **params))

    def query(self, text: str, params: dict[str, Any] | None = None) -> pl.DataFrame:
        """Run ad hoc SQL (the user's, or a composed query) and return a DataFrame."""
        return _to_polars(self._run("query", text, params))

    def close(self) -> None:
        self.con.close()

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _to_polars(table: pa.Table) -> pl.DataFrame:
    try:
        frame = pl.from_arrow(table)
    except (pl.exceptions.PolarsError, pa.ArrowException) as exc:  # e.g. INTERVAL or UNION columns
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise VprError(f"the query result has a column type polars cannot read: {first}") from None
    assert isinstance(frame, pl.DataFrame)
    return frame
