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
