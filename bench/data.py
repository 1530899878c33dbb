"""Benchmark data: the real SPEDTEST lake from ../shared, and synthetic matrices."""

from __future__ import annotations

import shutil
import tempfile
from functools import cache
from pathlib import Path

import numpy as np

from vpr_analytics.ingest.core import TechniqueMatrix, ingest
from vpr_analytics.ingest.ground_truth import GroundTruth
from vpr_analytics.lake import Lake

REPO = Path(__file__).resolve().parents[1]
VPRBENCH = REPO.parent / "shared" / "datasets" / "vpr-bench"
NORDLAND = REPO.parent / "shared" / "datasets"
WORK = Path(tempfile.mkdtemp(prefix="vpr-bench-"))


@cache
def spedtest_lake() -> Lake | None:
    if not VPRBENCH.exists():
        return None
    from vpr_analytics.ingest.vprbench import ingest_vprbench

    lake = Lake(WORK / "spedtest")
    ingest_vprbench(lake, VPRBENCH, "SPEDTEST")
    return lake


def synthetic_matrices(q: int, r: int, n_tech: int, seed: int = 0) -> tuple[GroundTruth, list[np.ndarray]]:
    """Matrices with a diagonal signal, so outcomes are neither all right nor all wrong."""
    rng = np.random.default_rng(seed)
    gt = GroundTruth.tolerance(q, r, 2)
    mats = []
    for t in range(n_tech):
        m = rng.random((q, r), dtype=np.float32)
        idx = np.arange(q)
        m[idx, np.minimum(idx * r // q, r - 1)] += 0.3 + 0.1 * t
        mats.append(m)
    return gt, mats


def synthetic_lake(name: str, q: int, r: int, n_tech: int) -> Lake:
    lake = Lake(WORK / name)
    gt, mats = synthetic_matrices(q, r, n_tech)
    ingest(lake, name, gt, [TechniqueMatrix(f"t{i}", m, "synthetic", "random + diagonal") for i, m in enumerate(mats)],
           source="synthetic")
    return lake


def cleanup() -> None:
    shutil.rmtree(WORK, ignore_errors=True)
