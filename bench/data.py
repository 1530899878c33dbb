"""Benchmark data: real SPEDTEST and Nordland lakes from ../shared, and synthetic matrices.

SPEDTEST (precomputed VPR-Bench matrices) ingests in seconds and lives in a temporary
folder. Nordland goes through image ingest (HOG and SAD on 2 x 3576 images), which takes
minutes, so its lake is kept in bench/.cache/ (gitignored) and reused while the extractor
code that produced it is unchanged; delete the folder to rebuild it.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from functools import cache
from pathlib import Path

import numpy as np

from vpr_analytics.ingest.core import TechniqueMatrix, ingest
from vpr_analytics.ingest.ground_truth import GroundTruth
from vpr_analytics.lake import Lake

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "datasets"
VPRBENCH = SHARED / "vpr-bench"
CORRIDOR = VPRBENCH / "datasets" / "corridor"
CACHE = Path(__file__).resolve().parent / ".cache"
WORK = Path(tempfile.mkdtemp(prefix="vpr-bench-"))
# image-ingest techniques of the Nordland lake; hog (thesis preset, scikit-image) dominates the
# one-off build (~0.1 s per image); VPR_BENCH_NORDLAND=hog_vprbench,sad builds ~5x faster
NORDLAND_TECHNIQUES = [t.strip() for t in os.environ.get("VPR_BENCH_NORDLAND", "hog,sad").split(",") if t.strip()]


@cache
def spedtest_lake() -> Lake | None:
    if not VPRBENCH.exists():
        return None
    from vpr_analytics.ingest.vprbench import ingest_vprbench

    lake = Lake(WORK / "spedtest")
    ingest_vprbench(lake, VPRBENCH, "SPEDTEST")
    return lake


def _code_stamp() -> str:
    """Changes when the extractors or image ingest change (the cached descriptors would)."""
    pkg = REPO / "vpr_analytics"
    digest = hashlib.sha1()
    for f in sorted([*(pkg / "extractors").glob("*.py"), pkg / "ingest" / "images.py"]):
        digest.update(f.name.encode())
        digest.update(f.read_bytes())
    return digest.hexdigest()[:16]


def _readable(root: Path) -> bool:
    """Whether the current schemas read the cached lake (a schema change may make it stale)."""
    from vpr_analytics.engine import Engine

    try:
        with Engine(root) as eng:
            for table in ("datasets", "ground_truth", "techniques", "scores", "score_stats", "outcomes"):
                if eng.query(f'SELECT count(*) AS n FROM "{table}"')["n"][0] == 0:
                    return False
    except Exception:  # noqa: BLE001 - any failure to read means: rebuild
        return False
    return True


@cache
def nordland_lake() -> tuple[Lake | None, str]:
    """(lake, how it was obtained): the Nordland lake (winter queries, summer refs, GT +-2) with
    hog and sad from image ingest, cached in bench/.cache/nordland."""
    if not (SHARED / "nordland").exists():
        return None, "Nordland images not found"
    from vpr_analytics.datasets.registry import get_entry
    from vpr_analytics.ingest.images import ingest_images

    name = "nordland" if NORDLAND_TECHNIQUES == ["hog", "sad"] else "nordland-" + "-".join(NORDLAND_TECHNIQUES)
    root = CACHE / name
    stamp_file = CACHE / f"{name}.stamp.json"
    stamp = {"code": _code_stamp(), "techniques": NORDLAND_TECHNIQUES}
    if (root.exists() and stamp_file.exists() and json.loads(stamp_file.read_text()) == stamp
            and _readable(root)):
        return Lake(root), f"cached lake {root.relative_to(REPO)} (image ingest of {', '.join(NORDLAND_TECHNIQUES)})"
    shutil.rmtree(root, ignore_errors=True)
    CACHE.mkdir(parents=True, exist_ok=True)
    lake = Lake(root)
    ingest_images(lake, get_entry("nordland"), SHARED, NORDLAND_TECHNIQUES, progress=False, replace_dataset=True)
    stamp_file.write_text(json.dumps(stamp))
    return lake, f"built now by image ingest of {', '.join(NORDLAND_TECHNIQUES)} into {root.relative_to(REPO)}"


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


def synthetic_lake(name: str, q: int, r: int, n_tech: int, top_k: int | None = None) -> Lake:
    lake = Lake(WORK / name)
    gt, mats = synthetic_matrices(q, r, n_tech)
    techs = [TechniqueMatrix(f"t{i}", m, "synthetic", "random + diagonal") for i, m in enumerate(mats)]
    kwargs = {"top_k": top_k} if top_k is not None else {}
    ingest(lake, name, gt, techs, source="synthetic", **kwargs)
    return lake


def cleanup() -> None:
    shutil.rmtree(WORK, ignore_errors=True)
