"""An ingest into a filesystem that fills up fails cleanly and leaves the lake as it was."""

from __future__ import annotations

import errno
import subprocess

import numpy as np
import pytest
from test_lake import snapshot

from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError
from vpr_analytics.ingest.core import TechniqueMatrix, ingest
from vpr_analytics.ingest.ground_truth import GroundTruth
from vpr_analytics.lake import Lake


def _ingest(root, size, version):
    gt = GroundTruth.tolerance(size, size, 1)
    rng = np.random.default_rng(version)
    mats = [TechniqueMatrix(f"t{i}", rng.random((size, size)), "disk", "x") for i in range(2)]
    ingest(Lake(root), "d", gt, mats, source=f"v{version}")


@pytest.fixture
def small_fs(tmp_path):
    """A 3 MiB tmpfs (needs root, as in CI); skipped where mounting is not allowed."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=3m", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here (needs root)")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_real_full_filesystem(small_fs):
    root = small_fs / "lake"
    _ingest(root, 40, 1)  # small: fits
    before = snapshot(root)
    with pytest.raises(VprError, match="No space left on device"):
        _ingest(root, 700, 2)  # 2 x 490k random float32 (3.9 MB) cannot fit in 3 MiB
    assert snapshot(root) == before
    with Engine(root) as eng:
        assert eng.query("SELECT source FROM datasets")["source"].to_list() == ["v1"]
    assert Lake(root).leftovers() == []


def test_simulated_enospc_at_commit(tmp_path, monkeypatch):
    root = tmp_path / "lake"
    _ingest(root, 20, 1)
    before = snapshot(root)
    import vpr_analytics.lake as lake_mod

    def no_space(self, root_):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(lake_mod.Manifest, "write", no_space)
    with pytest.raises(VprError, match="cannot commit .* No space left on device"):
        _ingest(root, 20, 2)
    monkeypatch.undo()
    assert snapshot(root) == before
    assert Lake(root).leftovers() == []
