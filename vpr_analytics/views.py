"""SQL views over the lake's Parquet files, shared by the engine and the lake's DuckDB file."""

from __future__ import annotations

from pathlib import Path

from .manifest import Manifest
from .schema import TableSchema, all_schemas


def _quote_path(path: Path) -> str:
    return "'" + str(path).replace("'", "''") + "'"


def _file_columns(files: list[Path]) -> set[str]:
    """Column names found in any of the files (Parquet footers only; unreadable files are skipped)."""
    import pyarrow.parquet as pq

    names: set[str] = set()
    for f in files:
        try:
            names.update(pq.read_schema(f).names)
        except (OSError, ValueError):  # `vpr lake check` names damaged files; reading reports them
            continue
    return names


def view_sql(table: TableSchema, root: Path, manifest: Manifest) -> str:
    """A SELECT over exactly the manifest's files of the table (so a reader keeps a
    consistent snapshot), or an empty typed SELECT when it has none."""
    hive_types = ", ".join(f"'{p}': VARCHAR" for p in table.partition_by)
    # union_by_name: files written before a column was declared read it as NULL
    hive = f", union_by_name = true, hive_partitioning = true, hive_types = {{{hive_types}}}" if table.partition_by else ", union_by_name = true"
    files = [root / f for f in manifest.table_files(table.name)]
    if files:
        present = _file_columns(files) | set(table.partition_by)
        cols = ", ".join(
            f'CAST("{c.name}" AS {c.duckdb_type}) AS "{c.name}"' if c.name in present
            else f'CAST(NULL AS {c.duckdb_type}) AS "{c.name}"'  # declared after every file was written
            for c in table.columns
        )
        listed = ", ".join(_quote_path(f) for f in files)
        return f"SELECT {cols} FROM read_parquet([{listed}]{hive})"
    nulls = ", ".join(f'CAST(NULL AS {c.duckdb_type}) AS "{c.name}"' for c in table.columns)
    return f"SELECT {nulls} FROM (SELECT 1) AS empty_table WHERE false"


def write_duckdb_file(root: Path, manifest: Manifest) -> None:
    """Write `<root>/lake.duckdb`, whose views let the DuckDB CLI read the lake's snapshot."""
    import os
    import sys

    import duckdb

    path = root / "lake.duckdb"
    tmp = root / f".lake.duckdb.{os.getpid()}.tmp"
    tmp.unlink(missing_ok=True)
    try:
        con = duckdb.connect(str(tmp))
        for table in all_schemas().values():
            con.execute(f'CREATE OR REPLACE VIEW "{table.name}" AS {view_sql(table, root.resolve(), manifest)}')
        con.close()
        os.replace(tmp, path)
    except (OSError, duckdb.Error) as exc:  # a user's open DuckDB session must not fail a commit
        print(f"warning: could not refresh {path}: {exc}", file=sys.stderr)
        tmp.unlink(missing_ok=True)
