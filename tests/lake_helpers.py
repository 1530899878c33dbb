"""Helpers of the lake-integrity tests: run `vpr` in this process, hash every file of a lake."""

from __future__ import annotations

import contextlib
import hashlib
import io
from pathlib import Path


def run(argv: list[str]) -> tuple[int, str, str]:
    """`vpr argv` in this process through the CLI's own error handler: (status, stdout, stderr)."""
    from vpr_analytics.cli.main import main

    out, err = io.StringIO(), io.StringIO()
    code = 0
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            main(argv)
        except SystemExit as exc:
            code = int(exc.code or 0)
    return code, out.getvalue(), err.getvalue()


def every_file(root: Path) -> dict[str, str]:
    """Every file under `root` (the lock and the manifest copies included) with its hash."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}
