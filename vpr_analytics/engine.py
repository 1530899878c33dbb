"""Engine: the one place that runs SQL, over views named after the lake's tables."""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path
from typing import Any

import duckdb
import polars as pl
import pyarrow as pa

from . import sqlfiles
from .errors import VprError
from .lake import Lake
from .readonly import Reads
from .schema import all_schemas
from .verify import Verifier
from .views import derived_views, view_sql, with_derived

THREADS_ENV = "VPR_THREADS"


def default_threads() -> int | None:
    """DuckDB's thread count from $VPR_THREADS (set by `vpr --threads N`), else DuckDB's default."""
    raw = os.environ.get(THREADS_ENV, "").strip()
    if not raw:
        return None
    if not raw.isdigit() or int(raw) < 1:
        raise VprError(f"{THREADS_ENV}={raw!r}: the thread count must be a positive integer")
    return int(raw)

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
    Before a query runs, the files of every lake table it names are verified against the
    manifest's hashes (vpr_analytics/verify.py); `verify=False` skips that (benchmarks only).
    `threads` (default: $VPR_THREADS, else DuckDB's choice) sets DuckDB's thread count;
    results do not depend on it.
    """

    def __init__(self, root: Path | str, *, threads: int | None = None, verify: bool = True):
        self.root = Path(root).resolve()
        self.verify = verify
        self.con = duckdb.connect(":memory:")
        threads = threads or default_threads()
        if threads:
            self.con.execute(f"SET threads = {int(threads)}")
        self._verifier: Verifier | None = None
        self._derived: dict[str, str] = {}
        self.refresh()

    def refresh(self) -> None:
        """(Re)create one view per declared table over the lake's current snapshot, then the
        derived views of sql/views/ (system_outcomes, the *_latest views, ...)."""
        manifest = Lake(self.root).manifest()
        tables = all_schemas()
        self._verifier = Verifier(self.root, manifest, list(tables)) if self.verify else None
        self._derived = dict(derived_views())
        for table in tables.values():
            text = f'CREATE OR REPLACE VIEW "{table.name}" AS {view_sql(table, self.root, manifest)}'
            try:
                self.con.execute(text)
            except duckdb.Error as exc:
                if self._verifier is not None:  # a damaged footer: name the file as any reader would
                    self._verifier.tables([table.name])
                raise SqlError(f"opening table {table.name} of lake {self.root}", str(exc).strip().splitlines()[0], text) from exc
        for name, text in self._derived.items():
            statement = f'CREATE OR REPLACE VIEW "{name}" AS {text}'
            try:
                self.con.execute(statement)
            except duckdb.Error as exc:
                raise SqlError(f"creating view {name}", str(exc).strip().splitlines()[0], statement) from exc

    def verify_reads(self, reads: Reads) -> None:
        """Verify what a checked ad hoc query reads: the tables it names, or every file of the
        lake when it calls a table function that may read files directly."""
        if self._verifier is not None:
            if reads.files:
                self._verifier.everything()
            else:
                self._verifier.tables(set(reads.tables))
                self._verifier.named_in(with_derived(" ".join(t for t in reads.tables if t in self._derived), self._derived))

    def restrict_to_lake(self) -> None:
        """From now on refuse SQL that reads files outside the lake (users' ad hoc SQL; what
        may run at all is decided before, by readonly.check_read_only), and any change of
        settings."""
        root = str(self.root).replace("'", "''") + "/"
        self.con.execute(f"SET allowed_directories = ['{root}']")
        self.con.execute("SET enable_external_access = false")
        self.con.execute("SET lock_configuration = true")

    def register(self, name: str, data: pl.DataFrame | pa.Table) -> None:
        """Expose an in-memory table to SQL under `name` (replacing any previous one). The name
        of a derived view (system_outcomes, ...) is refused: the frame would hide that view."""
        if name in self._derived:
            raise VprError(f"cannot register an in-memory table as {name!r}: that is the name of a derived view")
        arrow = data.to_arrow() if isinstance(data, pl.DataFrame) else data
        self.con.unregister(name) if name in self._registered() else None
        self.con.register(name, arrow)

    def _registered(self) -> set[str]:
        rows = self.con.execute("SELECT view_name FROM duckdb_views() WHERE temporary").fetchall()
        return {r[0] for r in rows}

    def _run(self, what: str, text: str, params: dict[str, Any] | None) -> pa.Table:
        if self._verifier is not None:
            self._verifier.named_in(with_derived(text, self._derived))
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
