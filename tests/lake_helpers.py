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


def rewrite_in_step(root: Path, rel: str, table) -> None:
    """Replace the lake file `rel` by the Arrow `table` and record its new hash in the manifest
    (and its kept copy), as if a writer had committed it: readers then accept the file."""
    import pyarrow.parquet as pq

    from vpr_analytics.manifest import Manifest
    from vpr_analytics.verify import file_sha256

    pq.write_table(table, root / rel)
    manifest = Manifest.parse((root / "_manifest.json").read_bytes(), "manifest")
    manifest.files[rel] = {"rows": table.num_rows, "bytes": (root / rel).stat().st_size,
                           "sha256": file_sha256(root / rel)}
    manifest.write(root)
