"""Lake table declarations (data_schema/<table>.toml) and the checks run on every write."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from .errors import VprError
from .paths import SCHEMA_DIR

_ARROW_TYPES: dict[str, pa.DataType] = {
    "string": pa.string(),
    "bool": pa.bool_(),
    "int32": pa.int32(),
    "int64": pa.int64(),
    "float32": pa.float32(),
    "float64": pa.float64(),
    "timestamp": pa.timestamp("us", tz="UTC"),
    "list<string>": pa.list_(pa.string()),
    "list<int32>": pa.list_(pa.int32()),
    "list<float32>": pa.list_(pa.float32()),
    "binary": pa.binary(),
}

_DUCKDB_TYPES = {
    "string": "VARCHAR",
    "bool": "BOOLEAN",
    "int32": "INTEGER",
    "int64": "BIGINT",
    "float32": "FLOAT",
    "float64": "DOUBLE",
    "timestamp": "TIMESTAMPTZ",
    "list<string>": "VARCHAR[]",
    "list<int32>": "INTEGER[]",
    "list<float32>": "FLOAT[]",
    "binary": "BLOB",
}


@dataclass(frozen=True)
class Column:
    name: str
    type: str
    nullable: bool = False
    min: float | None = None
    max: float | None = None
    finite: bool = False
    description: str = ""

    @property
    def arrow_type(self) -> pa.DataType:
        return _ARROW_TYPES[self.type]

    @property
    def duckdb_type(self) -> str:
        return _DUCKDB_TYPES[self.type]


@dataclass(frozen=True)
class TableSchema:
    name: str
    description: str
    columns: tuple[Column, ...]
    partition_by: tuple[str, ...]
    key: tuple[str, ...]
    kind: str = "core"  # "core" tables come from ingest, "result" tables from analyses
    check_key: bool = True
    extra: dict = field(default_factory=dict)

    @property
    def column_names(self) -> list[str]:
        return [c.name for c in self.columns]

    @property
    def file_columns(self) -> list[Column]:
        """Columns stored inside the Parquet files (partition columns live in the path)."""
        return [c for c in self.columns if c.name not in self.partition_by]

    def arrow_schema(self, *, with_partitions: bool = True) -> pa.Schema:
        cols = self.columns if with_partitions else tuple(self.file_columns)
        return pa.schema([pa.field(c.name, c.arrow_type, nullable=c.nullable) for c in cols])

    def column(self, name: str) -> Column:
        for c in self.columns:
            if c.name == name:
                return c
        raise KeyError(name)

    def conform(self, table: pa.Table, *, origin: str = "", constants: dict[str, str] | None = None) -> pa.Table:
        """Cast `table` to this schema (column order included) and run the declared checks.

        With `constants` (partition values), `table` holds only the file columns and the
        result does too. Raises VprError naming the table, column and offending value.
        """
        where = f"table {self.name}" + (f" ({origin})" if origin else "")
        expected = [c.name for c in self.file_columns] if constants is not None else self.column_names
        # a nullable column the writer does not know about (declared later) is stored as null
        for name in expected:
            if name not in table.column_names and self.column(name).nullable:
                table = table.append_column(name, pa.nulls(table.num_rows, self.column(name).arrow_type))
        missing = [c for c in expected if c not in table.column_names]
        extra = [c for c in table.column_names if c not in expected]
        if missing or extra:
            raise VprError(f"{where}: columns missing {missing}, unexpected {extra}")
        if constants is not None:
            for name, value in constants.items():
                _check_column(where, self.column(name), pa.chunked_array([pa.array([value])]))
            arrays = [_cast_checked(where, col, table.column(col.name)) for col in self.file_columns]
            return pa.Table.from_arrays(arrays, schema=self.arrow_schema(with_partitions=False))
        arrays = [_cast_checked(where, col, table.column(col.name)) for col in self.columns]
        out = pa.Table.from_arrays(arrays, schema=self.arrow_schema())
        if self.check_key and self.key and out.num_rows:
            _check_key(where, out, self.key)
        return out


def _cast_checked(where: str, col: Column, arr: pa.ChunkedArray) -> pa.ChunkedArray:
    try:
        arr = arr.cast(col.arrow_type, safe=True)
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError, pa.ArrowTypeError) as exc:
        raise VprError(f"{where}: column {col.name} cannot be stored as {col.type}: {exc}") from None
    _check_column(where, col, arr)
    return arr


def _check_column(where: str, col: Column, arr: pa.ChunkedArray) -> None:
    if not col.nullable and arr.null_count:
        raise VprError(f"{where}: column {col.name} has {arr.null_count} null value(s)")
    if pa.types.is_floating(arr.type) and (col.finite or col.min is not None or col.max is not None):
        values = arr.to_numpy(zero_copy_only=False)
        bad = ~np.isfinite(values) & ~np.isnan(values) if col.nullable else ~np.isfinite(values)
        if col.finite and bad.any():
            raise VprError(f"{where}: column {col.name} has {int(bad.sum())} non-finite value(s), e.g. {values[bad][0]}")
    if col.min is not None or col.max is not None:
        lo = pc.min(arr).as_py()
        hi = pc.max(arr).as_py()
        if col.min is not None and lo is not None and lo < col.min:
            raise VprError(f"{where}: column {col.name} has value {lo} below its minimum {col.min}")
        if col.max is not None and hi is not None and hi > col.max:
            raise VprError(f"{where}: column {col.name} has value {hi} above its maximum {col.max}")


def _check_key(where: str, table: pa.Table, key: tuple[str, ...]) -> None:
    import polars as pl

    frame = pl.from_arrow(table.select(list(key)))
    assert isinstance(frame, pl.DataFrame)
    n_unique = frame.n_unique()
    if n_unique != frame.height:
        dup = frame.filter(frame.is_duplicated()).row(0, named=True)
        raise VprError(f"{where}: key {list(key)} is not unique, e.g. {dup}")


def _parse(path: Path) -> TableSchema:
    try:
        raw = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError) as exc:
        raise VprError(f"{path}: not valid TOML: {exc}") from None
    try:
        return _schema_from(path, raw)
    except (KeyError, TypeError, AttributeError, ValueError) as exc:  # a key missing or of the wrong type
        raise VprError(f"{path}: not a table declaration ({type(exc).__name__}: {exc})") from None


def _schema_from(path: Path, raw: dict) -> TableSchema:
    known = {"table", "description", "partition_by", "key", "kind", "check_key", "column"}
    unknown = set(raw) - known
    if unknown:
        raise VprError(f"{path}: unknown keys {sorted(unknown)}")
    cols = []
    for c in raw.get("column", []):
        if c.get("type") not in _ARROW_TYPES:
            raise VprError(f"{path}: column {c.get('name')!r} has unknown type {c.get('type')!r}")
        cols.append(Column(**c))
    schema = TableSchema(
        name=raw["table"],
        description=raw.get("description", ""),
        columns=tuple(cols),
        partition_by=tuple(raw.get("partition_by", [])),
        key=tuple(raw.get("key", [])),
        kind=raw.get("kind", "core"),
        check_key=raw.get("check_key", True),
    )
    if schema.name != path.stem:
        raise VprError(f"{path}: declares table {schema.name!r}, expected {path.stem!r}")
    for name in (*schema.partition_by, *schema.key):
        if name not in schema.column_names:
            raise VprError(f"{path}: {name!r} is in partition_by/key but not a column")
    return schema


@cache
def all_schemas(schema_dir: Path = SCHEMA_DIR) -> dict[str, TableSchema]:
    """Every table declared under data_schema/, by logical name."""
    return {p.stem: _parse(p) for p in sorted(schema_dir.glob("*.toml"))}


def schema(name: str) -> TableSchema:
    try:
        return all_schemas()[name]
    except KeyError:
        raise VprError(f"no table {name!r} is declared in data_schema/") from None
