"""Readers running while a writer replaces the same dataset see old or new data, never a mix."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
from test_crash_safety import WRITER, run_writer

VPR = [sys.executable, "-m", "vpr_analytics.cli"]

CONSISTENCY_SQL = (
    "SELECT (SELECT min(source) FROM datasets) AS lo, (SELECT max(source) FROM datasets) AS hi, "
    "(SELECT min(floor(similarity)) FROM scores) AS smin, (SELECT max(floor(similarity)) FROM scores) AS smax, "
    "(SELECT count(*) FROM outcomes) AS n_out"
)


@pytest.mark.slow
def test_readers_during_replacing_ingests(tmp_path):
    root = tmp_path / "lake"
    assert run_writer(root, 1) == 0
    writer = subprocess.Popen(
        [sys.executable, "-c", f"import sys, subprocess\nfor v in [2, 1, 2, 1, 2, 1]:\n"
         f"    assert subprocess.run([sys.executable, '-c', {WRITER!r}, {str(root)!r}, str(v)]).returncode == 0\n"],
    )
    seen = set()
    runs = 0
    deadline = time.monotonic() + 90
    try:
        while writer.poll() is None and time.monotonic() < deadline:
            out = subprocess.run([*VPR, "--lake", str(root), "sql", "--format", "csv", CONSISTENCY_SQL],
                                 capture_output=True, text=True, timeout=60)
            assert out.returncode == 0, out.stderr
            lo, hi, smin, smax, n_out = out.stdout.strip().splitlines()[1].split(",")
            assert lo == hi and smin == smax, out.stdout  # one version only
            assert int(n_out) == 90
            seen.add(lo)
            runs += 1
    finally:
        writer.wait(timeout=120)
    assert writer.returncode == 0
    assert runs >= 3
    assert seen <= {"version 1", "version 2"}


def test_second_writer_fails_cleanly_with_no_wait(tmp_path):
    from vpr_analytics.lake import Lake

    root = tmp_path / "lake"
    lake = Lake(root)
    with lake.lock():
        out = subprocess.run([*VPR, "--lake", str(root), "--no-wait", "ingest", "matrix", "/nonexistent.npy",
                              "--dataset", "d", "--technique", "t", "--gt-tolerance", "1"],
                             capture_output=True, text=True, timeout=60)
    assert out.returncode == 1
    assert out.stderr.startswith("Error: ")
    assert "Traceback" not in out.stderr
