"""SwitchFuse units (docs/methods.md §5): named, ordered technique lists read from a TOML file.

The file holds one table, `[units]`, with one key per unit:

    [units]
    seasonal = ["alexnet_vpr", "amosnet", "hog"]
    illumination = ["hybridnet", "cohog", "calc"]

Units keep the file's order; each list's first technique is the unit's primary. The
package ships the thesis's units (table 5.2) as `vpr_analytics/fusion_units.toml`. Every
problem is a VprError naming the file and the line.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..errors import VprError
from ..paths import resource_path
from ..slug import slugify

DEFAULT_UNITS_FILE = resource_path("vpr_analytics", "fusion_units.toml")
_UNIT_NAME = re.compile(r"^[A-Za-z0-9_-]+$")
_TOML_POSITION = re.compile(r"\(at line (\d+), column (\d+)\)")
RESERVED_NAMES = frozenset({"union", "query_id", "fold", "fused_ref_id", "fused_score", "correct", "n_fused", "status",
                            "n_selected", "n_selected_correct", "fused_correct"})


@dataclass(frozen=True)
class Unit:
    """A named, ordered technique list (first = primary); `line` is where the file defines it."""

    name: str
    techniques: tuple[str, ...]
    line: int = 0


def _line_of(text: str, key: str, *, table: str | None = "units") -> int:
    """1-based line defining `key` (inside `[table]`, or dotted `table.key`), 0 if not found."""
    quoted = rf"(?:{re.escape(key)}|\"{re.escape(key)}\"|'{re.escape(key)}')"
    current = None
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        header = re.match(r"^\[\[?\s*([^\]]+?)\s*\]\]?", line)
        if header:
            current = header.group(1).strip("\"'")
            parts = [p.strip().strip("\"'") for p in current.split(".")]
            if parts == ([key] if table is None else [table, key]) or (table is None and parts[0] == key):
                return n
            continue
        if table is None or current == table:
            if re.match(rf"^{quoted}\s*[=.]", line):
                return n
        if current is None and table is not None and re.match(rf"^{re.escape(table)}\s*\.\s*{quoted}\s*=", line):
            return n
    return 0


def _where(source: str, line: int) -> str:
    return f"{source}: line {line}" if line else source


def parse_units(text: str, source: str = "units file") -> list[Unit]:
    """The units declared in TOML `text` (see the module docstring), checked."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        pos = _TOML_POSITION.search(str(exc))
        if pos:
            where = f"{source}: line {pos.group(1)}"
        elif "end of document" in str(exc):
            where = f"{source}: line {max(len(text.splitlines()), 1)} (end of file)"
        else:
            where = source
        raise VprError(f"{where}: malformed TOML: {exc}") from None
    except RecursionError:  # tomllib recurses into nested arrays and tables
        raise VprError(f"{source}: malformed TOML: arrays or tables nested too deeply") from None
    unknown = [k for k in raw if k != "units"]
    if unknown:
        raise VprError(f"{_where(source, _line_of(text, unknown[0], table=None))}: unknown key {unknown[0]!r} "
                       "(the file holds one table, [units], with one key per unit)")
    table = raw.get("units")
    if not isinstance(table, dict):
        line = _line_of(text, "units", table=None)
        raise VprError(f"{_where(source, line)}: expected a [units] table with one key per unit, e.g. "
                       "seasonal = [\"alexnet_vpr\", \"amosnet\", \"hog\"]")
    if not table:
        raise VprError(f"{_where(source, _line_of(text, 'units', table=None))}: [units] declares no unit")
    units = []
    for name, techniques in table.items():
        line = _line_of(text, name)
        where = f"{_where(source, line)}: unit {name!r}"
        if not _UNIT_NAME.match(name) or name.lower() in RESERVED_NAMES:
            raise VprError(f"{where}: a unit name must be letters, digits, '_' or '-' and not one of "
                           f"{sorted(RESERVED_NAMES)}")
        if not isinstance(techniques, list):
            raise VprError(f"{where}: expected a list of technique ids, got {type(techniques).__name__}")
        if not techniques:
            raise VprError(f"{where}: is empty; list at least one technique id")
        bad = [t for t in techniques if not isinstance(t, str)]
        if bad:
            raise VprError(f"{where}: technique ids must be strings, got {bad[0]!r}")
        ids = [slugify(t, f"technique in unit {name!r}") for t in techniques]
        dup = sorted({t for t in ids if ids.count(t) > 1})
        if dup:
            raise VprError(f"{where}: lists technique(s) {dup} more than once")
        units.append(Unit(name, tuple(ids), line))
    return units


def load_units(path: Path | str | None = None) -> tuple[list[Unit], str]:
    """(units, source) from `path`, or from the file shipped with the package."""
    path = Path(path) if path is not None else DEFAULT_UNITS_FILE
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise VprError(f"cannot read units file {path}: {getattr(exc, 'strerror', None) or exc}") from None
    return parse_units(text, str(path)), str(path)


def resolve_units(units: list[Unit], available: list[str], source: str = "units file") -> tuple[list[Unit], list[str]]:
    """Drop techniques the dataset lacks (with a note each); a unit left empty is an error."""
    have = set(available)
    out, notes = [], []
    for unit in units:
        missing = [t for t in unit.techniques if t not in have]
        kept = tuple(t for t in unit.techniques if t in have)
        if missing:
            notes.append(f"unit {unit.name}: skipping technique(s) {', '.join(missing)}, not in the dataset")
        if not kept:
            raise VprError(f"{_where(source, unit.line)}: unit {unit.name!r} has none of its techniques "
                           f"({', '.join(unit.techniques)}) in the dataset, which has: {', '.join(sorted(have))}")
        out.append(Unit(unit.name, kept, unit.line))
    return out, notes


def union_techniques(units: list[Unit]) -> list[str]:
    """The units' lists concatenated in unit order, duplicates removed (first occurrence kept)."""
    out: list[str] = []
    for unit in units:
        out.extend(t for t in unit.techniques if t not in out)
    return out
