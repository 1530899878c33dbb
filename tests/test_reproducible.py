"""Bit-reproducible results: every analysis command prints, and stores, the same bytes on
every run, in fresh processes, with DuckDB on 1 thread and on 2.

The commands are the table tests/analysis_commands.py:ANALYSES (one line per command).
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from analysis_commands import ANALYSES, build_analysis_lake

TESTS = Path(__file__).resolve().parent

RUNNER = textwrap.dedent(
    """
    import contextlib, io, json, sys
    sys.path.insert(0, {tests!r})
    from analysis_commands import ANALYSES, argv_of
    from vpr_analytics.cli.main import main
    from vpr_analytics.engine import Engine
    from vpr_analytics.schema import all_schemas

    root, threads, repeats, out_path = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
    printed = {{}}
    for _ in range(repeats):
        for name, row in ANALYSES:
            out, err = io.StringIO(), io.StringIO()
            code = 0
            with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                try:
                    main(["--lake", root, "--threads", threads, *argv_of(row)])
                except SystemExit as exc:
                    code = int(exc.code or 0)
            printed.setdefault(name, []).append([code, out.getvalue(), err.getvalue()])
    stored = {{}}
    with Engine(root) as engine:  # every result table, but the time each run was made
        for table in all_schemas().values():
            if table.kind == "result":
                cols = [f'"{{c.name}}"' for c in table.columns if c.type != "timestamp"]
                frame = engine.query(f"SELECT {{', '.join(cols)}} FROM {{table.name}} ORDER BY ALL")
                stored[table.name] = json.dumps(frame.rows(), default=str)  # floats as repr: every bit
    json.dump({{"printed": printed, "stored": stored}}, open(out_path, "w"))
    """
).format(tests=str(TESTS))


def run_all(root: Path, threads: int, repeats: int, out: Path) -> dict:
    proc = subprocess.run([sys.executable, "-c", RUNNER, str(root), str(threads), str(repeats), str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(out.read_text())


@pytest.mark.slow
def test_every_analysis_is_bit_identical_across_runs_threads_and_processes(tmp_path):
    root = tmp_path / "lake"
    build_analysis_lake(root)
    # three fresh processes: 1 thread (each command twice in it), 2 threads, 2 threads again
    runs = [run_all(root, 1, 2, tmp_path / "t1.json"), run_all(root, 2, 1, tmp_path / "t2.json"),
            run_all(root, 2, 1, tmp_path / "t2b.json")]
    for name, _ in ANALYSES:
        outputs = [tuple(r[:2]) for run in runs for r in run["printed"][name]]
        assert len(outputs) == 4
        code, text = outputs[0]
        assert code == 0, (name, runs[0]["printed"][name][0][2])
        assert text.count("\n") >= 2, (name, text)  # a header and at least one row
        for other in outputs[1:]:
            assert other == outputs[0], f"{name}: output differs between runs\n{_first_difference(text, other[1])}"
    stored = [run["stored"] for run in runs]
    assert len(stored[0]) >= 10 and all(stored[0].values())
    for table in stored[0]:
        assert stored[1][table] == stored[0][table] == stored[2][table], f"result table {table} differs between runs"


def _first_difference(a: str, b: str) -> str:
    for x, y in zip(a.splitlines(), b.splitlines(), strict=False):
        if x != y:
            return f"  {x}\n  {y}"
    return "  (one output is longer)"


def test_thread_count_option_and_variable(make_lake, monkeypatch):
    import numpy as np
    from lake_helpers import run

    lake = make_lake("d", {"a": np.eye(3)}, [[0], [1], [2]])
    query = ["sql", "--format", "csv", "SELECT current_setting('threads') AS t"]
    monkeypatch.delenv("VPR_THREADS", raising=False)
    assert run(["--lake", str(lake.root), "--threads", "1", *query])[1].splitlines() == ["t", "1"]
    monkeypatch.setenv("VPR_THREADS", "2")
    assert run(["--lake", str(lake.root), *query])[1].splitlines() == ["t", "2"]
    monkeypatch.setenv("VPR_THREADS", "0")
    code, _, err = run(["--lake", str(lake.root), *query])
    assert code == 2 and "VPR_THREADS" in err
