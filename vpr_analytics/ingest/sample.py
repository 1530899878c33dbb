"""The embedded sample: VPR-Bench's precomputed Corridor matrices of its 10 techniques and the Corridor GT.

It ships inside the package (`vpr_analytics/sample/`, with VPR-Bench's MIT licence and the
citations) so a fresh install can run every analysis and the report offline:
`vpr ingest sample`, or `make report` with no DATASET. `tools/build_sample.py` makes the
file from a VPR-Bench tree; ingesting it writes exactly the scores, score_stats, outcomes
and ground truth that `vpr ingest vprbench ROOT --dataset corridor` writes
(tests/test_sample.py checks that when the tree is at hand).

The file is one `.npz` of plain arrays, read without pickle (docs/methods.md §8):
  folders (T,) str            VPR-Bench's technique folder names (ids are their slugs)
  similarity (T, Q, R) f32    each technique's similarity matrix, as ingest stores it
  encode_seconds, match_seconds (T,) f64   VPR-Bench's mean timings
  stored_top1, stored_query_ids (T, Q) f64 the ids the VPR-Bench files store (for ingest's notes)
  gt_query_id, gt_ref_id (P,) i32          the GT pairs; n_queries, n_refs () i64
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from ..errors import VprError
from ..lake import Lake
from ..paths import SAMPLE_DIR
from ..slug import slugify
from .core import IngestReport, TechniqueMatrix, ingest
from .ground_truth import GroundTruth
from .vprbench import DESCRIPTOR, stored_id_notes

SAMPLE_FILE = "corridor_vprbench.npz"
SAMPLE_DATASET = "corridor"
SAMPLE_SOURCE = "embedded sample: VPR-Bench precomputed matches of corridor"
ARRAYS = ("folders", "similarity", "encode_seconds", "match_seconds", "stored_top1", "stored_query_ids",
          "gt_query_id", "gt_ref_id", "n_queries", "n_refs")


def sample_path() -> Path:
    return SAMPLE_DIR / SAMPLE_FILE


def sample_techniques(path: Path | None = None) -> list[str]:
    """The technique ids of the sample (sorted), reading only its list of folders."""
    path = path or sample_path()
    try:
        with np.load(path, allow_pickle=False) as z:
            folders = z["folders"].tolist()
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise VprError(f"{path}: cannot read the embedded sample ({exc}); reinstall vpr-analytics") from None
    return sorted(slugify(f, "technique") for f in folders)


def read_sample(path: Path | None = None) -> tuple[GroundTruth, list[TechniqueMatrix], list[str]]:
    """The sample's GT, one TechniqueMatrix per technique (sorted by id) and ingest's notes."""
    path = path or sample_path()
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in ARRAYS if k not in z.files]
            if missing:
                raise VprError(f"{path}: not a vpr_analytics sample (no array {missing[0]!r})")
            a = {k: z[k] for k in ARRAYS}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise VprError(f"{path}: cannot read the embedded sample ({exc}); reinstall vpr-analytics") from None
    sim = a["similarity"]
    n_tech = len(a["folders"])
    if a["n_queries"].shape != () or a["n_refs"].shape != ():
        raise VprError(f"{path}: n_queries and n_refs must be scalars")
    if sim.ndim != 3 or sim.shape[0] != n_tech or sim.dtype != np.float32:
        raise VprError(f"{path}: similarity must be float32 of shape (techniques, Q, R), got {sim.dtype} {sim.shape}")
    gt = GroundTruth.from_pairs(a["gt_query_id"], a["gt_ref_id"], int(a["n_queries"]), int(a["n_refs"]),
                                kind="vprbench_npy", source=f"{path} (VPR-Bench corridor ground_truth_new.npy)")
    matrices, notes = [], []
    for i, folder in enumerate(a["folders"].tolist()):
        tid = slugify(folder, "technique")
        notes += stored_id_notes(tid, sim[i], a["stored_top1"][i], a["stored_query_ids"][i])
        # the folder's name, as `ingest vprbench` stores it (its id is the slug of it)
        matrices.append(TechniqueMatrix(folder, sim[i], source=f"{SAMPLE_SOURCE}/{folder}", descriptor=DESCRIPTOR,
                                        encode_seconds=float(a["encode_seconds"][i]),
                                        match_seconds=float(a["match_seconds"][i]),
                                        params={"vprbench_folder": folder}))
    matrices.sort(key=lambda m: slugify(m.technique, "technique"))
    return gt, matrices, notes


def ingest_sample(lake: Lake, *, wait: bool = True, top_k: int | None = None, progress: bool = True) -> IngestReport:
    """Ingest the embedded sample as dataset `corridor`, replacing what the lake held for it."""
    gt, matrices, notes = read_sample()
    notes.append("the embedded sample: VPR-Bench's precomputed Corridor matrices (MIT licence); cite VPR-Bench "
                 "(Zaffar et al., IJCV 2021) and Corridor (Milford, IJRR 2013): see vpr_analytics/sample/README.md")
    return ingest(lake, SAMPLE_DATASET, gt, matrices, source=SAMPLE_SOURCE, replace_dataset=True, wait=wait,
                  notes=notes, top_k=top_k, progress=progress)
