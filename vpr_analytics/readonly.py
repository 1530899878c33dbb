"""What a SQL text does, as DuckDB's own parser sees it: read-only checks for `vpr sql`, and
which lake tables a query reads (so the engine verifies those files before it runs).

`check_read_only(text)` splits the text with `duckdb.extract_statements` and allows only
statements whose type reads: SELECT (with VALUES, WITH, DESCRIBE, SHOW, SUMMARIZE, PIVOT
with an IN list, which DuckDB types as SELECT) whose parse tree holds no data-modifying
node (DuckDB accepts `WITH x AS (DELETE ... RETURNING *) SELECT ...`), EXPLAIN of such a
statement, and PRAGMAs that only report. Everything else is refused before anything runs.
No regular expression looks at the SQL: statement types come from the parser, parse trees
from `json_serialize_sql`, pragma names from `duckdb.tokenize`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import duckdb

from .errors import VprError

# query-node types of a statement that only reads
READ_NODES = frozenset({"SELECT_NODE", "SET_OPERATION_NODE", "RECURSIVE_CTE_NODE", "CTE_NODE"})
# PRAGMAs that report and change nothing
READ_PRAGMAS = frozenset({
    "table_info", "show", "show_tables", "show_tables_expanded", "show_databases", "database_list",
    "database_size", "version", "platform", "functions", "collations", "storage_info", "metadata_info",
    "user_agent",
})
# table functions that read no file (anything else may: read_parquet, glob, query('...') ...)
NO_FILE_FUNCTIONS = frozenset({"range", "generate_series", "unnest", "repeat", "repeat_row"})
NO_FILE_PREFIXES = ("duckdb_", "pragma_")


@dataclass(frozen=True)
class Reads:
    """What a query reads: the relation names in its FROM clauses (views, CTEs, tables), and
    whether it calls a table function that may read files (read_parquet, glob, query ...)."""

    tables: frozenset[str]
    files: bool


def refuse(what: str) -> VprError:
    return VprError(f"vpr sql runs read-only queries; {what} is refused")


def _kind(statement: Any) -> str:
    try:
        return str(statement.type.name)
    except ValueError as exc:  # a statement type this duckdb's Python API has no name for (UPDATE EXTENSIONS)
        raise refuse(f"a statement of a type unknown to duckdb's Python API ({exc})") from None


def _statements(text: str) -> list[Any]:
    try:
        statements = list(duckdb.extract_statements(text))
        for statement in statements:
            _kind(statement)
        return statements
    except ValueError as exc:
        raise refuse(f"a statement of a type unknown to duckdb's Python API ({exc})") from None
    except duckdb.Error as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise VprError(f"query failed: {first}") from None


def _tokens(text: str) -> list[tuple[str, int]]:
    """The statement's tokens but comments, as (text, start offset), by DuckDB's tokenizer."""
    found = duckdb.tokenize(text)
    ends = [pos for pos, _ in found[1:]] + [len(text)]
    return [(text[pos:end].strip(), pos) for (pos, kind), end in zip(found, ends, strict=True)
            if kind != duckdb.token_type.comment]


def _name(statement: Any, tokens: list[tuple[str, int]]) -> str:
    """How the refusal names a statement: its type, and its first keyword when that differs."""
    kind = _kind(statement).replace("_", " ")
    first = tokens[0][0].upper() if tokens else ""
    if kind == "PRAGMA" and first == "PRAGMA" and len(tokens) > 1:
        return f"PRAGMA {tokens[1][0]}"
    if kind == "MULTI":
        return "MULTI (a statement DuckDB runs as several, e.g. PIVOT without an IN list)"
    return kind if not first or first == kind.split()[0] else f"{kind} ({first})"


@lru_cache(maxsize=512)
def _tree(text: str) -> dict:
    """The parse tree of SELECT statements (json_serialize_sql); {'error': True, ...} otherwise."""
    con = duckdb.connect(":memory:")
    try:
        row = con.execute("SELECT json_serialize_sql($1)", [text]).fetchone()
        return json.loads(row[0]) if row else {"error": True, "error_message": "no parse tree"}
    except duckdb.Error as exc:
        return {"error": True, "error_message": str(exc)}
    finally:
        con.close()


def _walk(node: Any, tables: set[str], functions: set[str], nodes: set[str]) -> None:
    if isinstance(node, dict):
        kind = node.get("type")
        if kind == "BASE_TABLE" and isinstance(node.get("table_name"), str):
            tables.add(node["table_name"])
        elif kind == "TABLE_FUNCTION" and isinstance(node.get("function"), dict):
            functions.add(str(node["function"].get("function_name", "")))
        elif isinstance(kind, str) and kind.endswith("_NODE"):
            nodes.add(kind)
        for value in node.values():
            _walk(value, tables, functions, nodes)
    elif isinstance(node, list):
        for value in node:
            _walk(value, tables, functions, nodes)


def _reads_files(functions: set[str]) -> bool:
    return any(f.lower() not in NO_FILE_FUNCTIONS and not f.lower().startswith(NO_FILE_PREFIXES) for f in functions)


def reads(text: str) -> Reads | None:
    """What the SELECT statements of `text` read, or None when that cannot be told (a text
    that is not all SELECT): the caller then assumes it may read anything."""
    tree = _tree(text)
    if tree.get("error"):
        return None
    tables: set[str] = set()
    functions: set[str] = set()
    _walk(tree.get("statements", []), tables, functions, set())
    return Reads(frozenset(tables), _reads_files(functions))


def check_read_only(text: str) -> Reads:
    """Refuse (VprError) any statement of `text` that is not a read; return what it reads."""
    tables: set[str] = set()
    files = False
    for statement in _statements(text):
        got = _check_statement(statement, depth=0)
        tables |= got.tables
        files = files or got.files
    return Reads(frozenset(tables), files)


def _check_statement(statement: Any, *, depth: int) -> Reads:
    query = statement.query
    tokens = _tokens(query)
    kind = _kind(statement)
    if kind == "SELECT":
        tree = _tree(query)
        if tree.get("error"):
            raise refuse(f"a SELECT that DuckDB cannot show as a parse tree ({tree.get('error_message', '?')})")
        tables: set[str] = set()
        functions: set[str] = set()
        nodes: set[str] = set()
        _walk(tree.get("statements", []), tables, functions, nodes)
        writes = sorted(nodes - READ_NODES)
        if writes:
            raise refuse(f"{writes[0].removesuffix('_QUERY_NODE').removesuffix('_NODE')} inside a SELECT")
        return Reads(frozenset(tables), _reads_files(functions))
    if kind == "EXPLAIN" and depth == 0:
        return _check_explained(query, tokens)
    if kind == "PRAGMA" and len(tokens) > 1 and tokens[0][0].upper() == "PRAGMA":
        assign = len(tokens) > 2 and tokens[2][0] == "="
        if tokens[1][0].lower() in READ_PRAGMAS and not assign:
            return Reads(frozenset(), False)
    raise refuse(_name(statement, tokens))


def _check_explained(query: str, tokens: list[tuple[str, int]]) -> Reads:
    """EXPLAIN [ANALYZE] [(options)] <statement>: the statement explained must be a read
    (EXPLAIN ANALYZE runs it)."""
    pos = 1
    if pos < len(tokens) and tokens[pos][0].upper() == "ANALYZE":
        pos += 1
    if pos < len(tokens) and tokens[pos][0] == "(":
        depth = 0
        while pos < len(tokens):
            depth += {"(": 1, ")": -1}.get(tokens[pos][0], 0)
            pos += 1
            if depth == 0:
                break
    if pos < len(tokens) and tokens[pos][0].upper() == "ANALYZE":
        pos += 1
    inner = _statements(query[tokens[pos][1]:]) if pos < len(tokens) else []
    if len(inner) != 1:
        raise refuse("an EXPLAIN whose statement cannot be told apart")
    return _check_statement(inner[0], depth=1)
