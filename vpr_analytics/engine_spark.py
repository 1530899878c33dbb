"""SparkEngine: the Engine's API on Apache Spark, for lakes beyond one machine.

The same `sql/` files run here: each DuckDB-dialect text is transpiled by sqlglot to Spark
SQL when it runs (or replaced by its `sql/<family>/<stat>.spark.sql` override, see
vpr_analytics.sqlfiles), and `$name` parameters become Spark named parameter markers
`:name`, bound with `spark.sql(text, args=...)`, never spliced into the text. The lake's
tables are temp views over exactly the files of the lake's manifest (a consistent snapshot,
as the DuckDB views), Hive partition columns read as strings, cast to the declared types.

Results come back as Arrow, then polars, with the column types DuckDB gives for the same
statement: the DuckDB text runs once over empty relations of the same schemas (a schema
oracle, no data read), and Spark's columns are cast to those types (Spark's int32 counts,
decimals and so on). PySpark is an optional extra (`pip install 'vpr-analytics[spark]'`),
imported only when a SparkEngine is made.
"""

from __future__ import annotations

import logging
import os
import re
import shutil
import time
import warnings
from functools import lru_cache
from pathlib import Path
from typing import Any

import duckdb
import polars as pl
import pyarrow as pa

from . import sqlfiles
from .engine import Engine, SqlError
from .errors import VprError
from .lake import Lake
from .manifest import MANIFEST, Manifest
from .readonly import Reads
from .schema import TableSchema, all_schemas
from .sqlpipeline import to_polars
from .verify import Verifier
from .views import derived_views, with_derived

log = logging.getLogger("vpr_analytics.sql")

DIALECT = "spark"
DEFAULT_MASTER = "local[2]"
INSTALL_HINT = "pip install 'vpr-analytics[spark]' (in a checkout: .venv/bin/pip install 'pyspark>=3.5')"
_SPARK_TYPES = {
    "string": "string", "bool": "boolean", "int32": "int", "int64": "bigint", "float32": "float",
    "float64": "double", "timestamp": "timestamp", "list<string>": "array<string>",
    "list<int32>": "array<int>", "list<float32>": "array<float>", "binary": "binary",
}
# session settings: DuckDB-like semantics (NULL, not an error, for x / 0 and bad casts), UTC,
# partition folders read as strings (the views cast them to the declared types)
SESSION_CONF = {
    "spark.sql.session.timeZone": "UTC",
    "spark.sql.ansi.enabled": "false",
    "spark.sql.sources.partitionColumnTypeInference.enabled": "false",
    "spark.sql.execution.arrow.pyspark.enabled": "true",
}
LOCAL_CONF = {"spark.ui.enabled": "false", "spark.ui.showConsoleProgress": "false",
              "spark.sql.shuffle.partitions": "4", "spark.driver.memory": "2g"}
_QUIET_LOGGERS = ("SQLQueryContextLogger", "DataFrameQueryContextLogger")  # PySpark's own: every failure, as JSON
_MARKER = re.compile(r"'(?:[^']|'')*'|--[^\n]*|\$([A-Za-z_][A-Za-z0-9_]*)")


def unavailable_reason() -> str | None:
    """Why a Spark engine cannot start here (no PySpark, no Java), or None when it can."""
    try:
        import pyspark  # noqa: F401
    except ImportError:
        return f"the Spark engine needs PySpark, which is not installed: {INSTALL_HINT}"
    java_home = os.environ.get("JAVA_HOME")
    if not (java_home and Path(java_home, "bin", "java").exists()) and shutil.which("java") is None:
        return "the Spark engine needs Java 17 (set JAVA_HOME or put `java` on PATH)"
    return None


def start_session(master: str = DEFAULT_MASTER, *, app_name: str = "vpr-analytics",
                  conf: dict[str, str] | None = None, log_level: str = "FATAL") -> Any:
    """A SparkSession for `master` (the running one when there is one) with SESSION_CONF.

    `local[...]` masters also get LOCAL_CONF (no web UI, 4 shuffle partitions, 2 GiB driver).
    """
    reason = unavailable_reason()
    if reason:
        raise VprError(reason)
    from pyspark.sql import SparkSession

    # PySpark 4 warns about pandas >= 3 on first use; the engine moves data as Arrow, not pandas
    warnings.filterwarnings("ignore", message="PySpark does not yet fully support pandas", category=FutureWarning)
    settings = {**SESSION_CONF, **(LOCAL_CONF if master.startswith("local") else {}), **(conf or {})}
    if log_level in ("FATAL", "OFF", "ERROR"):  # the driver JVM's own start-up chatter, before setLogLevel
        settings.setdefault("spark.driver.extraJavaOptions", f"-Dlog4j2.configurationFile=file:{_quiet_log4j()}")
    builder = SparkSession.builder.master(master).appName(app_name)
    for key, value in settings.items():
        builder = builder.config(key, value)
    try:
        spark = builder.getOrCreate()
    except Exception as exc:  # the JVM did not start: Java missing or wrong, a bad master URL
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise VprError(f"could not start Spark with master {master!r}: {first} (the Spark engine needs Java 17)") from None
    spark.sparkContext.setLogLevel(log_level)
    for name in _QUIET_LOGGERS:  # a failing statement becomes one SqlError carrying the Spark SQL
        logging.getLogger(name).disabled = log_level in ("FATAL", "OFF")
    return spark


_LOG4J = """rootLogger.level = error
rootLogger.appenderRef.stderr.ref = stderr
appender.console.type = Console
appender.console.name = stderr
appender.console.target = SYSTEM_ERR
appender.console.layout.type = PatternLayout
appender.console.layout.pattern = %d{yy/MM/dd HH:mm:ss} %p %c{1}: %m%n
"""


def _quiet_log4j() -> Path:
    """A log4j2 configuration showing only errors (written once to the temp folder)."""
    import tempfile

    path = Path(tempfile.gettempdir()) / "vpr-analytics-spark-log4j2.properties"
    if not path.exists() or path.read_text() != _LOG4J:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(_LOG4J)
        os.replace(tmp, path)
    return path


class SparkEngine(Engine):
    """Runs the named statistics of sql/ and ad hoc SQL on Spark, with the Engine's API.

    `root` is a lake folder, or a Hadoop URI (`s3a://bucket/lake`, `hdfs://...`) whose
    manifest Spark reads. `spark` reuses a running session (tests share one); otherwise a
    session for `master` is started here and stopped by close(). Each engine works in its
    own `newSession()`, so two engines' temp views never meet.
    """

    dialect = DIALECT

    def __init__(self, root: Path | str, *, master: str = DEFAULT_MASTER, spark: Any = None,
                 threads: int | None = None, conf: dict[str, str] | None = None, log_level: str = "FATAL"):
        self.root: Path | str = str(root).rstrip("/") if _is_uri(root) else Path(root).resolve()
        if threads and master == DEFAULT_MASTER:
            master = f"local[{int(threads)}]"
        # a session this engine started is stopped by close(); a running one (passed, or found
        # by getOrCreate, as when tests run the CLI) is left running
        self._owns_session = spark is None and _running_session() is None
        self._base = spark if spark is not None else start_session(master, conf=conf, log_level=log_level)
        self.spark = self._base.newSession()
        for key, value in SESSION_CONF.items():
            self.spark.conf.set(key, value)
        self._oracle = _SchemaOracle()
        self._registered: dict[str, Any] = {}  # temporary views: name -> cached frame (or None)
        self._verifier: Verifier | None = None
        self._derived: dict[str, str] = {}
        self.refresh()

    # -- the lake -------------------------------------------------------------------------

    def _path(self, relative: str) -> str:
        return f"{self.root}/{relative}" if isinstance(self.root, str) else str(self.root / relative)

    def _manifest(self) -> Manifest:
        if isinstance(self.root, Path):
            return Lake(self.root).manifest()
        try:  # through Hadoop's FileSystem: Spark's readers skip files named _* as hidden
            context = self._base.sparkContext
            path = context._jvm.org.apache.hadoop.fs.Path(self._path(MANIFEST))
            stream = path.getFileSystem(context._jsc.hadoopConfiguration()).open(path)
            try:
                text = context._jvm.org.apache.commons.io.IOUtils.toString(stream, "UTF-8")
            finally:
                stream.close()
        except Exception as exc:
            raise VprError(f"cannot read the lake's manifest {self._path(MANIFEST)}: {str(exc).splitlines()[0]}") from None
        return Manifest.parse(text, self._path(MANIFEST))

    def refresh(self) -> None:
        """(Re)create one temp view per declared table over the lake's current snapshot; on a
        local lake, each table's files are verified against the manifest before a query names it."""
        manifest = self._manifest()
        self._verifier = Verifier(self.root, manifest, list(all_schemas())) if isinstance(self.root, Path) else None
        for table in all_schemas().values():
            files = manifest.table_files(table.name)
            self._table_frame(table, files).createOrReplaceTempView(table.name)
        self._derived = dict(derived_views())
        for name, text in self._derived.items():
            spark_text = f"CREATE OR REPLACE TEMP VIEW `{name}` AS {to_spark(text)}"
            try:
                self.spark.sql(spark_text)
            except Exception as exc:
                first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                raise SqlError(f"creating view {name}", first, spark_text) from exc

    def _table_frame(self, table: TableSchema, files: list[str]) -> Any:
        from pyspark.sql import functions as F

        if not files:
            return self.spark.createDataFrame([], schema=_ddl(table))
        # the schema is given, so no footer is read to infer it; partition folders are strings
        stored = ", ".join(f"`{c.name}` {'string' if c.name in table.partition_by else _SPARK_TYPES[c.type]}"
                           for c in table.columns)
        frame = (self.spark.read.schema(stored).option("basePath", self._path(table.name))
                 .parquet(*[self._path(f) for f in files]))
        return frame.select([F.col(f"`{c.name}`").cast(_SPARK_TYPES[c.type]).alias(c.name) for c in table.columns])

    # -- the Engine's primitives ----------------------------------------------------------

    def _put(self, table: str, data: pa.Table) -> None:
        arrow = _spark_compatible(data)
        self._oracle.register(table, arrow.schema)
        if arrow.num_rows == 0:
            frame = self.spark.createDataFrame([], schema=_arrow_ddl(arrow.schema))
        elif _accepts_arrow():
            frame = self.spark.createDataFrame(arrow)
        else:  # PySpark 3.5: through pandas, with the schema stated
            frame = self.spark.createDataFrame(arrow.to_pandas(), schema=_arrow_ddl(arrow.schema))
        frame.createOrReplaceTempView(table)
        self._registered[table] = None

    def _render(self, stat: sqlfiles.SqlFile, text: str, renames: dict[str, str]) -> str:
        if stat.path == sqlfiles.SQL_DIR / f"{stat.name}.sql":  # a file of sql/: its override, if any
            native = sqlfiles.load(stat.name, dialect=DIALECT)
            if native.dialect == DIALECT:  # written in Spark SQL: parameters renamed alike, as :name markers
                return named_markers(sqlfiles.rename_params(native.text, renames))
        return to_spark(text)

    def _alias(self, name: str, table: str) -> str:
        return f"{name} AS (SELECT * FROM {table})"

    def _frame(self, what: str, text: str, params: dict[str, Any]) -> Any:
        if self._verifier is not None:
            self._verifier.named_in(with_derived(text, self._derived))
        missing = [k for k in params if f":{k}" not in text]
        if missing:
            raise SqlError(what, f"parameters {missing} are not bound in the Spark SQL (sqlglot output)", text)
        try:
            return self.spark.sql(text, args={k: _spark_arg(v) for k, v in params.items()} or None)
        except Exception as exc:
            raise _spark_error(what, exc, text) from exc

    def _execute(self, what: str, text: str, duckdb_text: str, params: dict[str, Any]) -> pa.Table:
        if not text.strip():  # as DuckDB: an empty statement gives an empty table
            return pa.table({})
        start = time.perf_counter()
        frame = self._frame(what, text, params)
        try:
            result = _collect(frame)
        except Exception as exc:
            raise _spark_error(what, exc, text) from exc
        expected = self._oracle.schema(duckdb_text, params)
        log.debug("%s (spark): %d rows in %.3fs\n%s", what, result.num_rows, time.perf_counter() - start, text)
        return conform(result, expected)

    def _create(self, table: str, what: str, text: str, duckdb_text: str, params: dict[str, Any], *,
                count: bool = False) -> int | None:
        try:  # computed now, its lineage cut: later steps read the rows, not a growing plan
            frame = self._frame(what, text, params).localCheckpoint(eager=True)
            rows = int(frame.count()) if count else None
        except Exception as exc:
            raise _spark_error(what, exc, text) from exc
        frame.createOrReplaceTempView(table)
        self._registered[table] = frame
        schema = self._oracle.schema(duckdb_text, params)
        if schema is not None:
            self._oracle.register(table, schema)
        return rows

    def _columns(self, table: str) -> tuple[str, ...]:
        return tuple(self.spark.table(table).columns)

    def _drop(self, table: str) -> None:
        frame = self._registered.pop(table, None)
        try:
            if frame is not None:
                frame.unpersist()
            self.spark.catalog.dropTempView(table)
        except Exception:  # a stopped session has nothing left to drop
            pass
        self._oracle.drop(table)

    # -- running SQL ----------------------------------------------------------------------

    def query(self, text: str, params: dict[str, Any] | None = None) -> pl.DataFrame:
        """Run ad hoc SQL, written in DuckDB's dialect as for Engine, and return a DataFrame."""
        return to_polars(self._execute("query", to_spark(text), text, params or {}))

    def verify_reads(self, reads: Reads) -> None:
        if self._verifier is not None:
            self._verifier.tables(set(reads.tables))
            self._verifier.named_in(with_derived(" ".join(t for t in reads.tables if t in self._derived),
                                                 self._derived))

    def close(self) -> None:
        for name in [*(n for n, _ in derived_views()), *all_schemas(), *self._registered]:
            try:
                self.spark.catalog.dropTempView(name)
            except Exception:  # a stopped session has nothing left to drop
                break
        self._oracle.close()
        if self._owns_session:
            self._base.stop()

    def __enter__(self) -> SparkEngine:
        return self


def _spark_error(what: str, exc: BaseException, text: str) -> VprError:
    if isinstance(exc, VprError):
        return exc
    message = str(exc).strip()
    return SqlError(what, message.splitlines()[0] if message else type(exc).__name__, text)


@lru_cache(maxsize=512)
def to_spark(text: str) -> str:
    """DuckDB-dialect SQL as Spark SQL (sqlglot); `$name` parameters become `:name` markers."""
    import sqlglot
    from sqlglot.errors import ErrorLevel, SqlglotError

    try:  # what sqlglot cannot express in Spark is an error, not a warning and a wrong query
        out = sqlglot.transpile(text, read="duckdb", write="spark", unsupported_level=ErrorLevel.RAISE)
    except SqlglotError as exc:
        raise VprError(f"cannot transpile to Spark SQL ({str(exc).splitlines()[0]}); a statistic "
                       "needs a sql/<family>/<stat>.spark.sql override") from None
    if len(out) > 1:
        raise VprError(f"expected one SQL statement, sqlglot read {len(out)}")
    return out[0] if out else ""


def named_markers(text: str) -> str:
    """`$name` parameters of a Spark-dialect override as Spark's `:name` markers (strings and
    comments left alone); values are still bound, never spliced."""
    return _MARKER.sub(lambda m: f":{m.group(1)}" if m.group(1) else m.group(0), text)


def conform(table: pa.Table, expected: pa.Schema | None) -> pa.Table:
    """Spark's result with DuckDB's column names and types (by position) when they are known;
    otherwise with decimals as float64 (Spark types unsuffixed literals such as 0.5 as DECIMAL)."""
    if expected is None or len(expected) != table.num_columns:
        arrays = [c.cast(pa.float64()) if pa.types.is_decimal(c.type) else c for c in table.columns]
        return pa.Table.from_arrays(arrays, names=table.column_names)
    arrays = []
    for column, field in zip(table.columns, expected, strict=True):
        try:
            arrays.append(column if column.type == field.type else column.cast(field.type))
        except (pa.ArrowInvalid, pa.ArrowNotImplementedError, pa.ArrowTypeError) as exc:
            raise VprError(f"column {field.name}: Spark's {column.type} cannot be read as DuckDB's {field.type}: {exc}") from None
    return pa.Table.from_arrays(arrays, schema=pa.schema([pa.field(f.name, f.type) for f in expected]))


class _SchemaOracle:
    """DuckDB over empty relations of the lake's and the registered tables' schemas: runs the
    DuckDB text of a statement to learn its result types without reading any data."""

    def __init__(self) -> None:
        self.con = duckdb.connect(":memory:")
        for table in all_schemas().values():
            nulls = ", ".join(f'CAST(NULL AS {c.duckdb_type}) AS "{c.name}"' for c in table.columns)
            self.con.execute(f'CREATE VIEW "{table.name}" AS SELECT {nulls} FROM (SELECT 1) AS e WHERE false')
        for name, text in derived_views():
            self.con.execute(f'CREATE VIEW "{name}" AS {text}')
        self._registered: dict[str, pa.Table] = {}

    def register(self, name: str, schema: pa.Schema) -> None:
        if name in self._registered:
            self.con.unregister(name)
        self._registered[name] = schema.empty_table()
        self.con.register(name, self._registered[name])

    def drop(self, name: str) -> None:
        if self._registered.pop(name, None) is not None:
            self.con.unregister(name)

    def schema(self, text: str, params: dict[str, Any]) -> pa.Schema | None:
        try:
            return self.con.sql(text, params=params or None).to_arrow_table().schema
        except duckdb.Error:  # not DuckDB SQL (an ad hoc Spark query): keep Spark's types
            return None

    def close(self) -> None:
        self.con.close()


def _running_session() -> Any:
    if unavailable_reason():
        return None
    from pyspark.sql import SparkSession

    return getattr(SparkSession, "_instantiatedSession", None) or SparkSession.getActiveSession()


def _is_uri(root: Path | str) -> bool:
    return isinstance(root, str) and "://" in root


def _ddl(table: TableSchema) -> str:
    return ", ".join(f"`{c.name}` {_SPARK_TYPES[c.type]}" for c in table.columns)


def _spark_compatible(table: pa.Table) -> pa.Table:
    """Arrow types Spark reads: unsigned ints widened, large/view strings and lists plain."""
    return pa.Table.from_arrays([_plain(c) for c in table.columns], names=table.column_names)


def _plain_type(t: pa.DataType) -> pa.DataType:
    if pa.types.is_dictionary(t):
        return _plain_type(t.value_type)
    if pa.types.is_large_string(t) or getattr(pa.types, "is_string_view", lambda _: False)(t):
        return pa.string()
    if pa.types.is_large_binary(t):
        return pa.binary()
    if pa.types.is_unsigned_integer(t):
        return pa.int64() if t.bit_width >= 32 else pa.int32()
    if pa.types.is_large_list(t) or pa.types.is_list(t) or getattr(pa.types, "is_list_view", lambda _: False)(t):
        return pa.list_(_plain_type(t.value_type))
    return t


def _plain(column: pa.ChunkedArray) -> pa.ChunkedArray:
    target = _plain_type(column.type)
    return column if target == column.type else column.cast(target)


_ARROW_DDL = {
    pa.string(): "string", pa.bool_(): "boolean", pa.int8(): "tinyint", pa.int16(): "smallint",
    pa.int32(): "int", pa.int64(): "bigint", pa.float32(): "float", pa.float64(): "double",
    pa.binary(): "binary", pa.date32(): "date", pa.null(): "string",
}


def _arrow_ddl_type(t: pa.DataType) -> str:
    if t in _ARROW_DDL:
        return _ARROW_DDL[t]
    if pa.types.is_timestamp(t):
        return "timestamp" if t.tz else "timestamp_ntz"
    if pa.types.is_list(t):
        return f"array<{_arrow_ddl_type(t.value_type)}>"
    if pa.types.is_decimal(t):
        return f"decimal({t.precision},{t.scale})"
    raise VprError(f"the Spark engine cannot register a column of Arrow type {t}")


def _arrow_ddl(schema: pa.Schema) -> str:
    return ", ".join(f"`{f.name}` {_arrow_ddl_type(f.type)}" for f in schema)


@lru_cache(maxsize=1)
def _accepts_arrow() -> bool:
    """createDataFrame takes a pyarrow.Table from PySpark 4.0 on."""
    import pyspark

    return int(pyspark.__version__.split(".")[0]) >= 4


def _spark_arg(value: Any) -> Any:
    """A parameter value as Spark's `args` takes it (Python scalars and lists of them)."""
    if hasattr(value, "item") and not isinstance(value, list | tuple):
        return value.item()
    if isinstance(value, tuple | list):
        return [_spark_arg(v) for v in value]
    return value


def _collect(frame: Any) -> pa.Table:
    if hasattr(frame, "toArrow"):
        return frame.toArrow()
    batches = frame._collect_as_arrow()  # PySpark 3.5
    if batches:
        return pa.Table.from_batches(batches)
    return pa.Table.from_pandas(frame.toPandas(), preserve_index=False)
