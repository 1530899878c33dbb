"""Loading the named `.sql` files under sql/: header, declared parameters, checks.

A file starts with a header of `--` comment lines:

    -- name: metrics/pr_curve
    -- description: precision/recall points, one per distinct threshold (docs/methods.md §1)
    -- param: dataset      the dataset id
    -- param: recall_base  'all' (default convention) or 'queries'
    -- input: scored_outcomes (system, query_id, correct, score)

The body refers to parameters as `$name` (bound by the driver, never spliced into the
text) and to tables by their logical names from data_schema/. The loader refuses a body
that uses an undeclared parameter or declares one it never uses.

Whatever else the body reads is declared as an input, `-- input: name (col, ...)`: a
relation the caller supplies (an in-memory frame, or an earlier step of a pipeline,
vpr_analytics/sqlpipeline.py), with the columns the statistic reads from it. The engine
binds each input by name for that one statement and refuses a call that supplies more or
fewer inputs than the file declares; the loader refuses an input the body never names.
tests/test_sql_inputs.py parses every file (sqlglot) and fails on a relation that is
neither a lake table, a derived view of sql/views/, a CTE of the same file nor a declared
input.

Another engine's dialect (`load(name, dialect="spark")`) reads the override
`sql/family/statistic.<dialect>.sql` when one sits next to the statistic (written in that
dialect, same name and parameters, a `-- override:` header line saying why), and the
DuckDB file otherwise.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

from .errors import VprError
from .paths import SQL_DIR

_PARAM_USE = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")
_STRING_OR_COMMENT = re.compile(r"'(?:[^']|'')*'|--[^\n]*")
_PARAM_OR_SKIP = re.compile(r"'(?:[^']|'')*'|--[^\n]*|\$([A-Za-z_][A-Za-z0-9_]*)")
_IDENTIFIER = re.compile(r"^[a-z_][a-z0-9_]*$")
_INPUT = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)\s*\(([^()]*)\)\s*(.*)$")
_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
RESERVED_PARAMS = frozenset({"inputs"})  # the keyword of Engine.sql that carries the inputs


@dataclass(frozen=True)
class SqlFile:
    name: str
    description: str
    params: dict[str, str]
    text: str
    path: Path
    dialect: str = "duckdb"  # the dialect `text` is written in
    inputs: dict[str, tuple[str, ...]] = field(default_factory=dict)  # declared input -> columns read

    def check_inputs(self, given: Iterable[str]) -> None:
        """Refuse a call that binds other relations than the declared inputs."""
        names = set(given)
        missing = sorted(set(self.inputs) - names)
        extra = sorted(names - set(self.inputs))
        if missing or extra:
            raise VprError(f"SQL statistic {self.name}: inputs missing {missing}, not declared {extra} "
                           f"(it declares {sorted(self.inputs) or 'none'})")

    def check_params(self, given: dict[str, object]) -> None:
        missing = sorted(set(self.params) - set(given))
        extra = sorted(set(given) - set(self.params))
        if missing or extra:
            raise VprError(
                f"SQL statistic {self.name}: parameters missing {missing}, not declared {extra}"
            )


def _parse_input(path: Path, value: str) -> tuple[str, tuple[str, ...]]:
    """`name (col, col, ...)  what it is` of an `-- input:` line."""
    match = _INPUT.match(value.strip())
    if not match or not _IDENTIFIER.match(match.group(1)):
        raise VprError(f"{path}: an input is declared as `-- input: name (col, ...)` with a lower-case name, "
                       f"got {value.strip()!r}")
    columns = tuple(c.strip() for c in match.group(2).split(",") if c.strip())
    if not columns or any(not _IDENTIFIER.match(c) for c in columns):
        raise VprError(f"{path}: input {match.group(1)} must list the columns it reads, got ({match.group(2)})")
    return match.group(1), columns


def parse_sql_file(path: Path, name: str) -> SqlFile:
    header: dict[str, str] = {}
    params: dict[str, str] = {}
    inputs: dict[str, tuple[str, ...]] = {}
    body_lines = []
    in_header = True
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise VprError(f"{path}: cannot read the SQL file ({exc})") from None
    for line in lines:
        stripped = line.strip()
        if in_header and stripped.startswith("--"):
            content = stripped[2:].strip()
            key, _, value = content.partition(":")
            key = key.strip()
            if key == "param":
                pname, _, doc = value.strip().partition(" ")
                params[pname] = doc.strip()
            elif key == "input":
                iname, columns = _parse_input(path, value)
                if iname in inputs:
                    raise VprError(f"{path}: input {iname} is declared twice")
                inputs[iname] = columns
            elif key in ("name", "description") and value:
                header[key] = (header.get(key, "") + " " + value.strip()).strip()
            continue
        if stripped:
            in_header = False
        body_lines.append(line)
    text = "\n".join(body_lines).strip()
    if header.get("name") != name:
        raise VprError(f"{path}: header says name {header.get('name')!r}, expected {name!r}")
    if not text:
        raise VprError(f"{path}: no SQL after the header")
    used = set(_PARAM_USE.findall(_STRING_OR_COMMENT.sub("", text)))
    undeclared = sorted(used - set(params))
    unused = sorted(set(params) - used)
    if undeclared or unused:
        raise VprError(f"{path}: parameters used but not declared {undeclared}, declared but unused {unused}")
    reserved = sorted(set(params) & RESERVED_PARAMS)
    if reserved:
        raise VprError(f"{path}: {reserved} cannot be a parameter name (Engine.sql takes `inputs=` for the inputs)")
    words = set(_WORD.findall(_STRING_OR_COMMENT.sub("", text)))
    never = sorted(set(inputs) - words)
    if never:
        raise VprError(f"{path}: declares input(s) {never} that the SQL never reads")
    return SqlFile(name=name, description=header.get("description", ""), params=params, text=text, path=path,
                   inputs=inputs)


def rename_params(text: str, mapping: dict[str, str]) -> str:
    """`text` with each `$name` of `mapping` written `$<mapping[name]>` (strings and comments
    left alone): how a pipeline keeps the parameters of its steps apart."""
    def swap(match: re.Match[str]) -> str:
        name = match.group(1)
        return f"${mapping[name]}" if name is not None and name in mapping else match.group(0)
    return _PARAM_OR_SKIP.sub(swap, text)


@cache
def load(name: str, sql_dir: Path = SQL_DIR, dialect: str = "duckdb") -> SqlFile:
    """The statistic `family/statistic`, read from sql/family/statistic.sql (or its
    `statistic.<dialect>.sql` override for another engine's dialect, when there is one)."""
    path = sql_dir / f"{name}.sql"
    if not path.is_file():
        raise VprError(f"no SQL statistic {name!r} (looked for {path})")
    stat = parse_sql_file(path, name)
    override = sql_dir / f"{name}.{dialect}.sql"
    if dialect == "duckdb" or not override.is_file():
        return stat
    other = parse_sql_file(override, name)
    if set(other.params) != set(stat.params):
        raise VprError(f"{override}: declares parameters {sorted(other.params)}, {path} declares {sorted(stat.params)}")
    if other.inputs != stat.inputs:
        raise VprError(f"{override}: declares inputs {other.inputs}, {path} declares {stat.inputs}")
    return SqlFile(name, other.description, other.params, other.text, override, dialect, other.inputs)


def available(sql_dir: Path = SQL_DIR) -> list[str]:
    """Every statistic's name (dialect overrides `name.<dialect>.sql` are not statistics of their
    own, nor are the derived views of sql/views/, which vpr_analytics.views creates)."""
    names = (str(p.relative_to(sql_dir).with_suffix("")) for p in sql_dir.rglob("*.sql") if "." not in p.stem)
    return sorted(n for n in names if not n.startswith("views/"))
