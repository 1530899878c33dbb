"""Shared fixtures: small lakes built from numpy matrices, and the real data in ../shared."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vpr_analytics.ingest.core import TechniqueMatrix, ingest
from vpr_analytics.ingest.ground_truth import GroundTruth
from vpr_analytics.lake import Lake

REPO = Path(__file__).resolve().parents[1]
SHARED_DATASETS = REPO.parent / "shared" / "datasets"
VPRBENCH = SHARED_DATASETS / "vpr-bench"
NORDLAND = SHARED_DATASETS / "nordland"


def require_shared(path: Path = SHARED_DATASETS) -> Path:
    """Skip (with the reason) when ../shared/datasets is not beside the repository."""
    if not path.exists():
        pytest.skip(f"real data not found at {path} (../shared/datasets beside the repo)")
    return path


def build_lake(root: Path, dataset: str, matrices: dict[str, np.ndarray], gt: GroundTruth | list[list[int]]) -> Lake:
    """Ingest `matrices` (technique -> Q x R similarity) with `gt` into a lake at `root`."""
    lake = Lake(root)
    some = next(iter(matrices.values()))
    if not isinstance(gt, GroundTruth):
        gt = GroundTruth.from_lists(gt, some.shape[1], kind="test", source="test")
    ingest(lake, dataset, gt, [TechniqueMatrix(t, m, "test", "test matrix") for t, m in matrices.items()], source="test")
    return lake


@pytest.fixture
def make_lake(tmp_path: Path):
    """make_lake(dataset, {technique: matrix}, gt) -> Lake in a fresh temporary folder."""
    counter = iter(range(1000))

    def make(dataset: str, matrices: dict[str, np.ndarray], gt) -> Lake:
        return build_lake(tmp_path / f"lake{next(counter)}", dataset, matrices, gt)

    return make


@pytest.fixture(scope="session")
def real_lake(tmp_path_factory) -> Lake:
    """A lake with SPEDTEST and Corridor (all 10 VPR-Bench techniques) from ../shared."""
    require_shared(VPRBENCH)
    from vpr_analytics.ingest.vprbench import ingest_vprbench

    lake = Lake(tmp_path_factory.mktemp("real") / "lake")
    for ds in ("SPEDTEST", "corridor"):
        ingest_vprbench(lake, VPRBENCH, ds)
    return lake
