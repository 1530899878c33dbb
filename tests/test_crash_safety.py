"""A writer killed with SIGKILL anywhere leaves the old lake or the new one, never a mix."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from vpr_analytics.engine import Engine
from vpr_analytics.lake import Lake
from vpr_analytics.lake_check import check_lake

N_TECH = 3
WRITER = textwrap.dedent(
    """
    import sys
    import numpy as np
    from vpr_analytics.ingest.core import TechniqueMatrix, ingest
    from vpr_analytics.ingest.ground_truth import GroundTruth
    from vpr_analytics.lake import Lake
    root, version = sys.argv[1], int(sys.argv[2])
    rng = np.random.default_rng(version)
    gt = GroundTruth.tolerance(30, 40, 1)
    mats = [TechniqueMatrix(f"t{{i}}", rng.random((30, 40)) + version, "crash", "x") for i in range({n})]
    ingest(Lake(root), "d", gt, mats, source=f"version {{version}}")
    """
).format(n=N_TECH)

# (checkpoint, how many times it is reached by one ingest of N_TECH techniques)
# files written: datasets 1, ground_truth 1, techniques N, scores N, score_stats N, outcomes N
N_FILES = 2 + 4 * N_TECH
POINTS = (
    [("lake.write", i) for i in range(1, N_FILES + 1)]
    + [("ingest.outcomes", 1)]
    + [("lake.move", i) for i in range(1, N_FILES + 1)]
    + [("manifest.replace", 1), ("lake.before_manifest", 1), ("lake.after_manifest", 1)]
)


def run_writer(root: Path, version: int, kill_at: str | None = None) -> int:
    env = {"PATH": "/usr/bin:/bin"}
    if kill_at:
        env["VPR_KILL_AT"] = kill_at
    return subprocess.run([sys.executable, "-c", WRITER, str(root), str(version)], env=env,
                          capture_output=True, timeout=120).returncode


def state(root: Path) -> str:
    """Which version the lake shows for dataset d: 'old', 'new' or a description of the mix."""
    with Engine(root) as eng:
        sources = eng.query("SELECT DISTINCT source FROM datasets WHERE dataset = 'd'")["source"].to_list()
        levels = eng.query("SELECT DISTINCT technique, floor(min(similarity)) AS v FROM scores GROUP BY technique")
        n_out = eng.query("SELECT count(*) AS n FROM outcomes")["n"][0]
    versions = set(levels["v"].to_list())
    if sources == ["version 1"] and versions == {1.0} and levels.height == N_TECH and n_out == 30 * N_TECH:
        return "old"
    if sources == ["version 2"] and versions == {2.0} and levels.height == N_TECH and n_out == 30 * N_TECH:
        return "new"
    return f"mix: sources {sources}, score levels {sorted(versions)}, outcomes {n_out}"


@pytest.mark.slow
def test_sigkill_at_every_point(tmp_path):
    assert len(POINTS) >= 20
    survived = 0
    template = tmp_path / "template"
    assert run_writer(template, 1) == 0
    for name, count in POINTS:
        root = tmp_path / f"{name}-{count}"
        shutil.copytree(template, root)
        code = run_writer(root, 2, f"{name}:{count}")
        assert code == -signal.SIGKILL, f"{name}:{count} was never reached (exit {code})"
        want = "new" if name == "lake.after_manifest" else "old"
        assert state(root) == want, f"killed at {name}:{count}"
        lake = Lake(root)
        assert check_lake(lake) == []
        # the next writer succeeds, and repair leaves nothing behind
        assert run_writer(root, 2) == 0
        assert state(root) == "new"
        lake.repair()
        assert lake.leftovers() == []
        assert state(root) == "new"
        survived += 1
    assert survived == len(POINTS)


def test_lock_serialises_writers(tmp_path):
    from vpr_analytics.errors import VprError

    lake = Lake(tmp_path / "lake")
    with lake.lock(), pytest.raises(VprError, match="locked by another writer"), lake.transaction(wait=False):
        pass
    # released: a writer gets in now
    with lake.transaction(wait=False):
        pass
    assert np.all([p.name != ".staging" for p in (tmp_path / "lake").iterdir()])


# --- kill points beyond ingest: result tables, repair, recover, report writing ----------------

VPR_CLI = [sys.executable, "-m", "vpr_analytics.cli"]


def run_vpr(root: Path, argv: list[str], *, kill_at: str | None = None, trace: Path | None = None) -> int:
    env = {"PATH": "/usr/bin:/bin"}
    if kill_at:
        env["VPR_KILL_AT"] = kill_at
    if trace:
        env["VPR_FAULT_TRACE"] = str(trace)
    return subprocess.run([*VPR_CLI, "--lake", str(root), *argv], env=env, capture_output=True, timeout=300).returncode


def rerun(root: Path, argv: list[str]) -> int:
    """`vpr argv` again, in this process (the one killed was a child)."""
    from lake_helpers import run

    return run(["--lake", str(root), *argv])[0]


def kill_points(root: Path, argv: list[str], tmp: Path) -> list[str]:
    """Every checkpoint `vpr argv` reaches on a copy of `root`, as NAME:N; of a point reached
    many times, the first, the second and the last."""
    copy = tmp / "trace-lake"
    shutil.rmtree(copy, ignore_errors=True)
    shutil.copytree(root, copy)
    trace = tmp / "trace.txt"
    trace.unlink(missing_ok=True)
    assert run_vpr(copy, argv, trace=trace) == 0
    names = trace.read_text().split()
    counts = {n: names.count(n) for n in dict.fromkeys(names)}
    return [f"{n}:{i}" for n, c in counts.items() for i in sorted({1, min(2, c), c})]


def contents(root: Path) -> dict[str, str]:
    """Every table's rows, but the times runs were made at (a run made again gets its own)."""
    from vpr_analytics.schema import all_schemas

    out = {}
    with Engine(root) as eng:
        for t in all_schemas().values():
            cols = ", ".join(f'"{c.name}"' for c in t.columns if c.type != "timestamp")
            out[t.name] = repr(eng.query(f'SELECT {cols} FROM "{t.name}" ORDER BY ALL').rows())
    return out


def killed_copy(template: Path, tmp: Path, point: str, argv: list[str]) -> Path:
    root = tmp / point.replace(":", "-")
    shutil.copytree(template, root)
    code = run_vpr(root, argv, kill_at=point)
    assert code == -signal.SIGKILL, f"{point} was never reached (exit {code})"
    return root


@pytest.mark.slow
@pytest.mark.parametrize("argv, only", [
    (["metrics", "-d", "d", "--recall-base", "queries", "--format", "csv"], None),
    # two result tables in one transaction: killed between them, neither is there
    (["switchhit", "-d", "d", "-t", "t0,t1,t2", "--format", "csv"], ["results.write:2", "lake.move:2"]),
])
def test_sigkill_while_writing_result_tables(tmp_path, argv, only):
    template = tmp_path / "template"
    assert run_writer(template, 1) == 0
    points = only or kill_points(template, argv, tmp_path)
    if only is None:
        assert {"results.write:1", "lake.write:1", "lake.move:1", "manifest.replace:1",
                "lake.after_manifest:1"} <= set(points)
    old = contents(template)
    done = tmp_path / "done"
    shutil.copytree(template, done)
    assert rerun(done, argv) == 0
    new = contents(done)
    assert new != old
    for point in points:
        root = killed_copy(template, tmp_path, point, argv)
        committed = point.startswith(("manifest.history", "lake.after_manifest", "lake.collect"))
        assert contents(root) == (new if committed else old), point
        assert check_lake(Lake(root)) == [], point
        assert rerun(root, argv) == 0 and contents(root) == new
        Lake(root).repair()
        assert Lake(root).leftovers() == []


@pytest.mark.slow
def test_sigkill_during_repair(tmp_path):
    template = tmp_path / "template"
    assert run_writer(template, 1) == 0
    assert run_writer(template, 2) == 0  # version 1's files are retired
    assert run_writer(template, 1, "lake.move:3") == -signal.SIGKILL  # a dead writer's leftovers
    lake = Lake(template)
    assert lake.manifest().retired and lake.leftovers()
    before = contents(template)
    points = kill_points(template, ["lake", "repair"], tmp_path)
    assert {"repair.remove:1", "lake.collect:1", "manifest.replace:1"} <= set(points)
    for point in points:
        root = killed_copy(template, tmp_path, point, ["lake", "repair"])
        assert check_lake(Lake(root)) == [], point
        assert contents(root) == before, point
        assert rerun(root, ["lake", "repair"]) == 0
        assert Lake(root).leftovers() == [] and Lake(root).manifest().retired == {}
        assert contents(root) == before


@pytest.mark.slow
def test_sigkill_during_recover(tmp_path):
    from vpr_analytics.manifest import MANIFEST

    template = tmp_path / "template"
    assert run_writer(template, 1) == 0
    assert run_writer(template, 2) == 0
    before = contents(template)
    data = sorted(p.relative_to(template) for p in template.rglob("*.parquet"))
    (template / MANIFEST).write_bytes(b"x\n42\n")
    points = kill_points(template, ["lake", "recover"], tmp_path)
    assert {"recover.backup:1", "recover.before_manifest:1", "manifest.replace:1",
            "recover.after_manifest:1"} <= set(points)
    for point in points:
        root = killed_copy(template, tmp_path, point, ["lake", "recover"])
        assert sorted(p.relative_to(root) for p in root.rglob("*.parquet")) == data, point  # nothing lost
        assert rerun(root, ["lake", "recover"]) == 0
        assert check_lake(Lake(root)) == [] and contents(root) == before, point


@pytest.mark.slow
def test_sigkill_while_writing_a_report(tmp_path):
    root = tmp_path / "lake"
    assert run_writer(root, 1) == 0
    out = tmp_path / "reports" / "d.html"
    assert run_vpr(root, ["metrics", "-d", "d"]) == 0  # the report shows stored results
    argv = ["report", "-d", "d", "--out", str(out)]
    assert run_vpr(root, argv) == 0
    first = out.read_bytes()
    assert first.rstrip().endswith(b"</html>")
    for point in ("file.write:1", "file.rename:1"):
        assert run_vpr(root, argv, kill_at=point) == -signal.SIGKILL
        assert out.read_bytes() == first, point  # the previous report, whole
        assert [p.name for p in out.parent.iterdir() if p.name != out.name][0].startswith(".d.html.")
    out.unlink()
    assert run_vpr(root, argv, kill_at="file.rename:1") == -signal.SIGKILL
    assert not out.exists()  # never half a report under the name
    assert run_vpr(root, argv) == 0
    assert out.read_bytes().rstrip().endswith(b"</html>")
    assert sorted(p.name for p in out.parent.iterdir()) == ["d.html"]  # the dead writers' temporaries went
