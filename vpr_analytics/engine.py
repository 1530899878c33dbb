"""Engine: the one place that runs SQL, over views named after the lake's tables.

`Engine` is the interface every engine implements (a base class, as sqlmesh's engine
adapters share one): DuckDB on this machine (`DuckDBEngine`, what `Engine(root)` opens, as
`pathlib.Path(...)` opens the platform's path) and Apache Spark (`engine_spark.SparkEngine`).
Each names its SQL dialect (`dialect`, "duckdb" or "spark"). The analytics code sees only
the public part:

- `sql(name, inputs={...}, **params)` runs the statistic sql/<name>.sql (polars frame;
  `arrow(...)` for Arrow). Its declared inputs (`-- input:` lines) are bound, for this one
  statement, to the frames given, and a call must supply exactly the inputs it declares;
- `pipeline(name)` composes several statistics into CTE queries (vpr_analytics/sqlpipeline.py);
- `query(text, params)` runs ad hoc SQL (the user's, or a catalog lookup);
- `register(name, frame)` exposes a frame to ad hoc SQL, refused for the name of a lake
  table, a derived view or any statistic's declared input (those are bound per statement).

An engine implements the primitives the pipeline composes with: `_render` (a statistic's
text in its dialect), `_alias` (a CTE reading a temporary table), `_execute` (run a
statement), `_create` (a temporary table from a statement), `_put` (a temporary table from
a frame), `_columns` and `_drop`. Values are always bound parameters, never spliced.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import Any, ClassVar

import duckdb
import polars as pl
import pyarrow as pa

from . import sqlfiles
from .errors import VprError
from .lake import Lake
from .readonly import Reads
from .schema import all_schemas
from .sqlpipeline import Pipeline, to_polars
from .verify import Verifier
from .views import derived_views, view_sql, with_derived

THREADS_ENV = "VPR_THREADS"

log = logging.getLogger("vpr_analytics.sql")


def default_threads() -> int | None:
    """DuckDB's thread count from $VPR_THREADS (set by `vpr --threads N`), else DuckDB's default."""
    raw = os.environ.get(THREADS_ENV, "").strip()
    if not raw:
        return None
    if not raw.isdigit() or int(raw) < 1:
        raise VprError(f"{THREADS_ENV}={raw!r}: the thread count must be a positive integer")
    return int(raw)


class SqlError(VprError):
    """A query failed; carries the statistic's name and the SQL text that failed."""

    def __init__(self, what: str, message: str, sql: str):
        super().__init__(f"{what} failed: {message}")
        self.sql = sql


@cache
def declared_input_names() -> frozenset[str]:
    """Every name some statistic of sql/ declares as an input."""
    return frozenset(i for name in sqlfiles.available() for i in sqlfiles.load(name).inputs)


class Engine:
    """The engine interface (see the module docstring); `Engine(root)` opens a DuckDBEngine."""

    dialect: ClassVar[str] = ""
    root: Path | str
    debug: bool = False  # pipelines of this engine run in debug mode (vpr --debug); $VPR_SQL_DEBUG does too

    def __new__(cls, *args: Any, **kwargs: Any) -> Engine:
        return super().__new__(DuckDBEngine if cls is Engine else cls)

    # -- what analytics call --------------------------------------------------------------------

    def arrow(self, name: str, /, *, inputs: Mapping[str, pl.DataFrame | pa.Table] | None = None,
              **params: Any) -> pa.Table:
        """Run the statistic `name` (a file under sql/) with its declared parameters and inputs."""
        stat = sqlfiles.load(name)
        stat.check_params(params)
        stat.check_inputs(inputs or {})
        with Pipeline(self, "sql", debug=False) as p:
            for input_name, frame in (inputs or {}).items():
                p.frame(input_name, frame)
            p.step("result", name, **params)
            return p.fetch_arrow("result")[0]

    def sql(self, name: str, /, *, inputs: Mapping[str, pl.DataFrame | pa.Table] | None = None,
            **params: Any) -> pl.DataFrame:
        """`arrow(...)` as a polars DataFrame."""
        return to_polars(self.arrow(name, inputs=inputs, **params))

    def pipeline(self, name: str, *, debug: bool | None = None) -> Pipeline:
        """A pipeline of named SQL steps on this engine (vpr_analytics/sqlpipeline.py)."""
        return Pipeline(self, name, debug=debug)

    def query(self, text: str, params: dict[str, Any] | None = None) -> pl.DataFrame:
        """Run ad hoc SQL (the user's, or a composed query), written in DuckDB's dialect."""
        raise NotImplementedError

    def register(self, name: str, data: pl.DataFrame | pa.Table) -> None:
        """Expose an in-memory table to ad hoc SQL under `name` (replacing a previous one)."""
        self._check_register(name)
        self._put(name, data.to_arrow() if isinstance(data, pl.DataFrame) else data)

    def verify_reads(self, reads: Reads) -> None:
        """Verify the lake files a checked ad hoc query reads (`vpr sql`), where the engine can."""

    def restrict_to_lake(self) -> None:
        """Refuse ad hoc SQL that reads files outside the lake, where the engine can."""

    def relation_names(self) -> frozenset[str]:
        """The lake's table names and the derived views: what a pipeline step may not be called."""
        return frozenset(all_schemas()) | frozenset(n for n, _ in derived_views())

    def refresh(self) -> None:
        """(Re)create the views over the lake's current snapshot."""
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def __enter__(self) -> Engine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _check_register(self, name: str) -> None:
        if name in self.relation_names():
            raise VprError(f"cannot register an in-memory table as {name!r}: that is the name of a derived view "
                           "or lake table")
        if name in declared_input_names():
            raise VprError(f"cannot register an in-memory table as {name!r}: statistics declare it as an input, "
                           "which is bound per statement (engine.sql(..., inputs={...}) or a pipeline step)")

    # -- the primitives a pipeline composes with ------------------------------------------------

    def _render(self, stat: sqlfiles.SqlFile, text: str, renames: dict[str, str]) -> str:
        """The statistic's SQL `text` (DuckDB's, parameters renamed by `renames`) in this
        engine's dialect (a dialect override of the statistic, renamed alike, where there is one)."""
        raise NotImplementedError

    def _alias(self, name: str, table: str) -> str:
        """A CTE definition `name AS (...)` reading the temporary table `table`."""
        raise NotImplementedError

    def _execute(self, what: str, text: str, duckdb_text: str, params: dict[str, Any]) -> pa.Table:
        """Run `text` (this engine's dialect; `duckdb_text` the same in DuckDB's) and return Arrow."""
        raise NotImplementedError

    def _create(self, table: str, what: str, text: str, duckdb_text: str, params: dict[str, Any], *,
                count: bool = False) -> int | None:
        """A temporary table `table` holding the result of `text`; its row count when `count`."""
        raise NotImplementedError

    def _put(self, table: str, data: pa.Table) -> None:
        """A temporary table `table` holding `data` (replacing one of that name)."""
        raise NotImplementedError

    def _columns(self, table: str) -> tuple[str, ...]:
        raise NotImplementedError

    def _drop(self, table: str) -> None:
        raise NotImplementedError


class DuckDBEngine(Engine):
    """Runs the named statistics of sql/ and ad hoc SQL against a lake, on DuckDB.

    Before a query runs, the files of every lake table it names are verified against the
    manifest's hashes (vpr_analytics/verify.py); `verify=False` skips that (benchmarks only).
    `threads` (default: $VPR_THREADS, else DuckDB's choice) sets DuckDB's thread count;
    results do not depend on it.
    """

    dialect = "duckdb"
    root: Path

    def __init__(self, root: Path | str, *, threads: int | None = None, verify: bool = True):
        self.root = Path(root).resolve()
        self.verify = verify
        self.con = duckdb.connect(":memory:")
        self.con.execute("SET enable_progress_bar = false")  # long queries print nothing to the terminal
        threads = threads or default_threads()
        if threads:
            self.con.execute(f"SET threads = {int(threads)}")
        self._verifier: Verifier | None = None
        self._derived: dict[str, str] = {}
        self._frames: set[str] = set()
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

    def query(self, text: str, params: dict[str, Any] | None = None) -> pl.DataFrame:
        return to_polars(self._execute("query", text, text, params or {}))

    def close(self) -> None:
        self.con.close()

    # -- primitives -----------------------------------------------------------------------------

    def _verify(self, text: str) -> None:
        if self._verifier is not None:
            self._verifier.named_in(with_derived(text, self._derived))

    def _render(self, stat: sqlfiles.SqlFile, text: str, renames: dict[str, str]) -> str:
        return text

    def _alias(self, name: str, table: str) -> str:
        return f"{name} AS NOT MATERIALIZED (SELECT * FROM {table})"

    def _execute(self, what: str, text: str, duckdb_text: str, params: dict[str, Any]) -> pa.Table:
        self._verify(text)
        start = time.perf_counter()
        try:
            relation = self.con.sql(text, params=params or None)
            # a statement without a result (SET, CREATE, an empty text) gives an empty table
            result = relation.to_arrow_table() if relation is not None else pa.table({})
        except duckdb.Error as exc:
            raise SqlError(what, _first_line(exc), text) from exc
        log.debug("%s: %d rows in %.3fs\n%s", what, result.num_rows, time.perf_counter() - start, text)
        return result

    def _create(self, table: str, what: str, text: str, duckdb_text: str, params: dict[str, Any], *,
                count: bool = False) -> int | None:
        self._verify(text)
        statement = f"CREATE OR REPLACE TEMP TABLE {table} AS\n{text}"
        start = time.perf_counter()
        try:
            rows = self.con.execute(statement, params or None).fetchall()
        except duckdb.Error as exc:
            raise SqlError(what, _first_line(exc), statement) from exc
        n = int(rows[0][0]) if rows and rows[0] else None
        log.debug("%s: %s rows into %s in %.3fs\n%s", what, n, table, time.perf_counter() - start, text)
        return n

    def _put(self, table: str, data: pa.Table) -> None:
        if table in self._frames:
            self.con.unregister(table)
        self.con.register(table, data)
        self._frames.add(table)

    def _columns(self, table: str) -> tuple[str, ...]:
        return tuple(self.con.sql(f"SELECT * FROM {table} LIMIT 0").columns)

    def _drop(self, table: str) -> None:
        if table in self._frames:
            self.con.unregister(table)
            self._frames.discard(table)
        else:
            self.con.execute(f"DROP TABLE IF EXISTS {table}")


def _first_line(exc: BaseException) -> str:
    return str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__


