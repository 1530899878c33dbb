"""Build the embedded sample (vpr_analytics/sample/corridor_vprbench.npz) from a VPR-Bench tree.

    .venv/bin/python tools/build_sample.py [--vprbench ../shared/datasets/vpr-bench] [--check]

Reads VPR-Bench's Corridor ground truth and the precomputed matrices of every technique
with the same readers as `vpr ingest vprbench` (restricted unpickler), stores them as float32
(what ingest keeps) in one compressed `.npz` of plain arrays (layout: vpr_analytics/ingest/
sample.py), and copies VPR-Bench's LICENSE beside it. The zip members carry a fixed date, so
the same tree always gives the same bytes; `--check` rebuilds in memory and fails if the
committed file differs. This script is part of the repository, not of the package.
"""

from __future__ import annotations

import argparse
import io
import shutil
import sys
import zipfile
from pathlib import Path

import numpy as np

from vpr_analytics.ingest.readers import vprbench_ground_truth
from vpr_analytics.ingest.safe_pickle import load_npy
from vpr_analytics.ingest.sample import ARRAYS, SAMPLE_FILE
from vpr_analytics.ingest.vprbench import GT_FILE, MATCHES_FILE, read_precomputed, technique_folders

REPO = Path(__file__).resolve().parent.parent
OUT_DIR = REPO / "vpr_analytics" / "sample"
DATASET = "corridor"


def sample_arrays(root: Path) -> dict[str, np.ndarray]:
    """Every array of the sample, from VPR-Bench tree `root`."""
    folders = technique_folders(root / "precomputed_matches" / DATASET)
    names, sims, encode, match, top1s, qids = [], [], [], [], [], []
    for tid in sorted(folders):
        matrix, top1, query_ids = read_precomputed(folders[tid] / MATCHES_FILE, tid)
        names.append(folders[tid].name)
        sims.append(np.asarray(matrix.similarity).astype(np.float32))
        encode.append(matrix.encode_seconds)
        match.append(matrix.match_seconds)
        top1s.append(top1)
        qids.append(query_ids)
    n_queries, n_refs = sims[0].shape
    gt = vprbench_ground_truth(load_npy(root / "datasets" / DATASET / GT_FILE), n_refs, GT_FILE)
    arrays = {
        "folders": np.asarray(names, dtype=str),
        "similarity": np.stack(sims),
        "encode_seconds": np.asarray(encode, dtype=np.float64),
        "match_seconds": np.asarray(match, dtype=np.float64),
        "stored_top1": np.stack(top1s).astype(np.float64),
        "stored_query_ids": np.stack(qids).astype(np.float64),
        "gt_query_id": gt.query_ids.astype(np.int32),
        "gt_ref_id": gt.ref_ids.astype(np.int32),
        "n_queries": np.asarray(n_queries, dtype=np.int64),
        "n_refs": np.asarray(n_refs, dtype=np.int64),
    }
    assert tuple(arrays) == ARRAYS
    return arrays


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """A compressed .npz (what np.load reads) whose bytes depend on the arrays only."""
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as zf:
        for name, array in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asarray(array, order="C"), allow_pickle=False)
            zf.writestr(info, buf.getvalue(), compresslevel=9)
    return out.getvalue()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--vprbench", type=Path, default=REPO.parent / "shared" / "datasets" / "vpr-bench",
                        help="the VPR-Bench tree (datasets/corridor, precomputed_matches/corridor, LICENSE)")
    parser.add_argument("--check", action="store_true", help="fail if the committed sample differs from a rebuild")
    args = parser.parse_args()
    data = npz_bytes(sample_arrays(args.vprbench))
    target = OUT_DIR / SAMPLE_FILE
    if args.check:
        same = target.is_file() and target.read_bytes() == data
        print(f"{target}: {'up to date' if same else 'DIFFERS from a rebuild'}")
        return 0 if same else 1
    OUT_DIR.mkdir(parents=True, exist_ok=True)
    target.write_bytes(data)
    shutil.copyfile(args.vprbench / "LICENSE", OUT_DIR / "LICENSE")
    print(f"wrote {target} ({len(data) / 1e6:.2f} MB) and {OUT_DIR / 'LICENSE'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
