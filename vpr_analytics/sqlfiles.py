"""Loading the named `.sql` files under sql/: header, declared parameters, checks.

A file starts with a header of `--` comment lines:

    -- name: metrics/pr_curve
    -- description: precision/recall points, one per distinct threshold (docs/methods.md §1)
    -- param: dataset      the dataset id
    -- param: recall_base  'all' (default convention) or 'queries'

The body refers to parameters as `$name` (bound by the driver, never spliced into the
text) and to tables by their logical names from data_schema/. The loader refuses a body
that uses an undeclared parameter or declares one it never uses.

Another engine's dialect (`load(name, dialect="spark")`) reads the override
`sql/family/statistic.<dialect>.sql` when one sits next to the statistic (written in that
dialect, same name and parameters, a `-- override:` header line saying why), and the
DuckDB file otherwise.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from .errors import VprError
from .paths import SQL_DIR

_PARAM_USE = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")
_STRING_OR_COMMENT = re.compile(r"'(?:[^']|'')*'|--[^\n]*")


@dataclass(frozen=True)
class SqlFile:
    name: str
    description: str
    params: dict[str, str]
    text: str
    path: Path
    dialect: str = "duckdb"  # the dialect `text` is written in

    def check_params(self, given: dict[str, object]) -> None:
        missing = sorted(set(self.params) - set(given))
        extra = sorted(set(given) - set(self.params))
        if missing or extra:
            raise VprError(
                f"SQL statistic {self.name}: parameters missing {missing}, not declared {extra}"
            )


def parse_sql_file(path: Path, name: str) -> SqlFile:
    header: dict[str, str] = {}
    params: dict[str, str] = {}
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
    return SqlFile(name=name, description=header.get("description", ""), params=params, text=text, path=path)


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
    return SqlFile(name, other.description, other.params, other.text, override, dialect)


def available(sql_dir: Path = SQL_DIR) -> list[str]:
    """Every statistic's name (dialect overrides `name.<dialect>.sql` are not statistics of their
    own, nor are the derived views of sql/views/, which vpr_analytics.views creates)."""
    names = (str(p.relative_to(sql_dir).with_suffix("")) for p in sql_dir.rglob("*.sql") if "." not in p.stem)
    return sorted(n for n in names if not n.startswith("views/"))
