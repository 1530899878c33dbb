"""What a user reads or runs cites the project's docs/methods.md for formulas and defaults, never SPEC."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOREIGN = re.compile(r"\bSPEC\s+\d|SPEC\.md")  # the contract behind docs/methods.md is not the user's document
USER_FACING = ["README.md", "docs", "sql", "data_schema", "vpr_analytics", "Makefile"]


def user_files() -> list[Path]:
    out = []
    for name in USER_FACING:
        path = ROOT / name
        files = [path] if path.is_file() else sorted(path.rglob("*"))
        out += [f for f in files if f.is_file() and f.suffix in {"", ".md", ".sql", ".toml", ".py", ".txt"}
                and "__pycache__" not in f.parts]
    return out


def test_no_user_facing_file_cites_a_foreign_document():
    files = user_files()
    assert len(files) > 100  # the walk reached the package, its SQL and schemas
    bad = [f"{f.relative_to(ROOT)}:{n}: {line.strip()}" for f in files
           for n, line in enumerate(f.read_text(errors="replace").splitlines(), 1) if FOREIGN.search(line)]
    assert not bad, "cite docs/methods.md §N instead:\n" + "\n".join(bad[:20])
