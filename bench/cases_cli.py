"""CLI start-up: `vpr --version` and a `vpr sql` count query, each a fresh process, against the
floor of any Python tool on this stack, `python -c "import duckdb, polars"`, measured in the
same run. The lake is the embedded sample (needs no data beside the repository).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from vpr_analytics.ingest.sample import ingest_sample
from vpr_analytics.lake import Lake

from .data import WORK
from .harness import Row, compare, shape

COUNT_QUERY = "SELECT count(*) AS n FROM scores WHERE dataset = 'corridor'"


def _vpr() -> list[str]:
    """The installed `vpr` script beside this interpreter, else `python -m vpr_analytics.cli`."""
    script = Path(sys.executable).with_name("vpr")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "vpr_analytics.cli"]


def _run(argv: list[str]) -> str:
    return subprocess.run(argv, check=True, capture_output=True, text=True).stdout


def bench_cli_startup() -> list[Row]:
    lake = WORK / "cli-sample"
    ingest_sample(Lake(lake))
    vpr = _vpr()
    baseline = {"python import duckdb, polars": lambda: _run([sys.executable, "-c", "import duckdb, polars"])}
    data = shape("corridor sample", 111, 111, 10)
    rows = compare("vpr --version (process)", data, lambda: _run([*vpr, "--version"]), baseline,
                   extra={"command": "vpr --version"}, targets={"python import duckdb, polars": None})

    def count() -> str:
        return _run([*vpr, "--lake", str(lake), "sql", COUNT_QUERY, "--format", "csv"])

    def check(ours: object, _baseline: object) -> None:
        if str(ours).split() != ["n", str(111 * 111 * 10)]:
            raise AssertionError(f"vpr sql counted {ours!r}")

    rows += compare("vpr sql count (process)", data, count, baseline, check=check,
                    extra={"command": f'vpr sql "{COUNT_QUERY}"'}, targets={"python import duckdb, polars": None})
    shutil.rmtree(lake, ignore_errors=True)
    return rows
