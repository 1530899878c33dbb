"""SQL views over the lake's Parquet files, shared by the engine and the lake's DuckDB file.

Two kinds, declared in one place each: a view per table of data_schema/*.toml (`view_sql`),
and the derived views of sql/views/ (`derived_views`), e.g. `system_outcomes` (every system's
per-query outcomes) and the `*_latest` views of the newest run of each configuration.

A derived view is the file sql/views/<name>.sql (header `-- name: views/<name>`, a
description, no parameters). A file whose header has a `-- parts: col1, col2, ...` line is a
union: its body reads the pseudo-table `parts`, the UNION ALL of the files of the folder
sql/views/<name>/, each selecting those columns (so a new source of rows is one new file).
"""

from __future__ import annotations

import re
from functools import cache
from pathlib import Path

from .errors import VprError
from .manifest import Manifest
from .paths import SQL_DIR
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


VIEWS_FAMILY = "views"
_PARTS = re.compile(r"^--\s*parts:(.*)$", re.MULTILINE)
_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _parts_columns(path: Path) -> list[str] | None:
    header = []
    for line in path.read_text().splitlines():
        if not line.strip().startswith("--"):
            break
        header.append(line.strip())
    match = _PARTS.search("\n".join(header))
    return None if match is None else [c.strip() for c in match.group(1).split(",") if c.strip()]


def _view_text(sql_dir: Path, name: str) -> str:
    from . import sqlfiles

    path = sql_dir / VIEWS_FAMILY / f"{name}.sql"
    stat = sqlfiles.parse_sql_file(path, f"{VIEWS_FAMILY}/{name}")
    if stat.params:
        raise VprError(f"{path}: a view takes no parameters, it declares {sorted(stat.params)}")
    columns = _parts_columns(path)
    if columns is None:
        return stat.text
    folder = sql_dir / VIEWS_FAMILY / name
    files = sorted(folder.glob("*.sql"))
    if not files:
        raise VprError(f"{path}: declares parts but {folder} holds no .sql file")
    selects = []
    for i, part in enumerate(files):
        body = sqlfiles.parse_sql_file(part, f"{VIEWS_FAMILY}/{name}/{part.stem}")
        if body.params:
            raise VprError(f"{part}: a view part takes no parameters, it declares {sorted(body.params)}")
        selects.append(f"SELECT {', '.join(columns)} FROM (\n{body.text}\n) AS part_{i}")
    return "WITH parts AS (\n" + "\nUNION ALL\n".join(selects) + "\n)\n" + stat.text


@cache
def derived_views(sql_dir: Path = SQL_DIR) -> tuple[tuple[str, str], ...]:
    """(name, SELECT text) of every derived view of sql/views/, each after the views it reads."""
    names = sorted(p.stem for p in (sql_dir / VIEWS_FAMILY).glob("*.sql"))
    clash = sorted(set(names) & set(all_schemas()))
    if clash:
        raise VprError(f"derived view(s) {clash} have the name of a table declared in data_schema/")
    texts = {n: _view_text(sql_dir, n) for n in names}
    needs = {n: {w for w in _WORD.findall(t) if w in texts and w != n} for n, t in texts.items()}
    ordered: list[str] = []
    while len(ordered) < len(names):
        ready = [n for n in names if n not in ordered and needs[n] <= set(ordered)]
        if not ready:
            raise VprError(f"derived views read each other in a cycle: {sorted(set(names) - set(ordered))}")
        ordered.extend(ready)
    return tuple((n, texts[n]) for n in ordered)


def view_names() -> list[str]:
    """Every name ad hoc SQL can read: the declared tables, then the derived views."""
    return [*all_schemas(), *(name for name, _ in derived_views())]


def create_views(con: object, root: Path, manifest: Manifest) -> None:
    """CREATE OR REPLACE every table view, then every derived view, on a DuckDB connection."""
    for table in all_schemas().values():
        con.execute(f'CREATE OR REPLACE VIEW "{table.name}" AS {view_sql(table, root, manifest)}')  # type: ignore[attr-defined]
    for name, text in derived_views():
        con.execute(f'CREATE OR REPLACE VIEW "{name}" AS {text}')  # type: ignore[attr-defined]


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
        create_views(con, root.resolve(), manifest)
        con.close()
        os.replace(tmp, path)
    except (OSError, duckdb.Error) as exc:  # a user's open DuckDB session must not fail a commit
        print(f"warning: could not refresh {path}: {exc}", file=sys.stderr)
        tmp.unlink(missing_ok=True)


def with_derived(text: str, derived: dict[str, str]) -> str:
    """`text` (lower-cased) followed by the SQL of every derived view it names, recursively:
    what a reader must verify when it names a derived view are the lake tables that view reads."""
    lowered, seen = text.lower(), set()
    while True:
        more = [n for n in derived if n not in seen and n in lowered]
        if not more:
            return lowered
        seen.update(more)
        lowered += "\n" + "\n".join(derived[n].lower() for n in more)
