"""Ingest of a VPR-Bench tree: GT and every technique's precomputed similarity matrix.

Layout (docs/methods.md §8): `ROOT/datasets/NAME/ground_truth_new.npy` and
`ROOT/precomputed_matches/NAME/<technique>/precomputed_data_corrected.npy`, both Python-2
pickled object arrays, read with the restricted unpickler of `safe_pickle`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import VprError
from ..lake import Lake
from ..slug import slugify
from .core import IngestReport, TechniqueMatrix, ingest
from .readers import vprbench_ground_truth
from .safe_pickle import load_npy

GT_FILE = "ground_truth_new.npy"
MATCHES_FILE = "precomputed_data_corrected.npy"
DESCRIPTOR = "VPR-Bench precomputed matches (precomputed_data_corrected.npy)"


def _shown(name: str) -> str:
    """A folder name for a message: as is when printable, else its repr (the message stays one line)."""
    return name if name.isprintable() else repr(name)


def _slug_or_none(name: str) -> str | None:
    """The slug of a folder name, None when the name cannot be one (other folders may sit beside)."""
    try:
        return slugify(name)
    except VprError:
        return None


def _by_slug(parent: Path, name: str, what: str) -> Path:
    """The sub-folder of `parent` whose name slugs to the slug of `name`."""
    if not parent.is_dir():
        raise VprError(f"{parent}: no such folder (is the root a VPR-Bench tree?)")
    want = slugify(name, what)
    found = sorted(p for p in parent.iterdir() if p.is_dir() and _slug_or_none(p.name) == want)
    if not found:
        have = sorted(_shown(p.name) for p in parent.iterdir() if p.is_dir())
        raise VprError(f"unknown {what} {name!r} under {parent}; it has: {', '.join(have) or 'nothing'}")
    if len(found) > 1:
        raise VprError(f"{what} {name!r} is ambiguous under {parent}: {', '.join(_shown(p.name) for p in found)}")
    return found[0]


def technique_folders(matches: Path) -> dict[str, Path]:
    """Technique slug -> its folder, for every folder holding a precomputed matrix."""
    out: dict[str, Path] = {}
    for folder in sorted(p for p in matches.iterdir() if p.is_dir()):
        if (folder / MATCHES_FILE).is_file():
            tid = _slug_or_none(folder.name)
            if tid is None:  # a folder no id can be made from (`_`, `...`) is not a technique
                continue
            if tid in out:
                raise VprError(f"{matches}: folders {_shown(out[tid].name)} and {_shown(folder.name)} give the same "
                               f"technique id {tid}")
            out[tid] = folder
    return out


def read_precomputed(path: Path, technique: str) -> tuple[TechniqueMatrix, np.ndarray, np.ndarray]:
    """One technique's matrix and provenance, and the top-1 ref ids and query ids the file stores."""
    data = load_npy(path)
    if not data.dtype.hasobject or data.shape != (6,):
        raise VprError(f"{path}: expected VPR-Bench's 6-element object array (query ids, top-1 ids, top-1 "
                       f"scores, similarity matrix, encode s, match s), got {data.dtype} shape {data.shape}")
    try:
        sim = np.asarray(data[3], dtype=np.float64)
        top1 = np.asarray(data[1], dtype=np.float64).reshape(-1)
        query_ids = np.asarray(data[0], dtype=np.float64).reshape(-1)
        encode, match = float(data[4]), float(data[5])
    except (TypeError, ValueError) as exc:
        raise VprError(f"{path}: element is not numeric as VPR-Bench stores it ({exc})") from None
    if sim.ndim != 2 or sim.size == 0:
        raise VprError(f"{path}: the similarity matrix (element 3) must be a non-empty 2-D array, got shape {sim.shape}")
    matrix = TechniqueMatrix(technique, sim, source=str(path), descriptor=DESCRIPTOR,
                             encode_seconds=encode, match_seconds=match,
                             params={"vprbench_folder": path.parent.name})
    return matrix, top1, query_ids


def top1_disagreements(sim: np.ndarray, stored_top1: np.ndarray) -> int:
    """Queries whose stored top-1 id differs from the argmax of the float32 matrix (ties: lowest id)."""
    argmax = np.argmax(sim.astype(np.float32), axis=1)
    if stored_top1.shape != argmax.shape:
        return int(argmax.size)
    return int((stored_top1 != argmax).sum())


def stored_id_notes(technique: str, sim: np.ndarray, top1: np.ndarray, query_ids: np.ndarray) -> list[str]:
    """What ingest says when the ids a VPR-Bench file stores disagree with its matrix."""
    notes = []
    if not np.array_equal(query_ids, np.arange(sim.shape[0])):
        notes.append(f"{technique}: stored query ids are not 0..Q-1 in order; rows are taken as queries 0..Q-1")
    bad = top1_disagreements(sim, top1)
    if bad:
        notes.append(f"{technique}: stored top-1 ids disagree with the matrix argmax on {bad} of "
                     f"{sim.shape[0]} queries (outcomes follow the matrix)")
    return notes


def ingest_vprbench(
    lake: Lake,
    root: Path | str,
    dataset: str,
    techniques: list[str] | None = None,
    *,
    replace_dataset: bool | None = None,
    wait: bool = True,
    top_k: int | None = None,
    replace_names: bool = False,
) -> IngestReport:
    """Ingest dataset `dataset` of the VPR-Bench tree at `root` (every technique, or those named).

    Folder names are matched by slug, so `SPEDTEST` and `spedtest` find the same folder;
    the folders' own names are stored as the dataset's and techniques' names
    (`replace_names`: see `ingest.core.check_names`).
    By default all techniques replace the whole dataset; naming techniques adds them to
    (or replaces them in) a dataset already in the lake with the same GT. `top_k`: see
    `ingest.core.ingest` (top-K storage of `scores`).
    """
    root = Path(root)
    if not root.is_dir():
        raise VprError(f"{root}: no such folder (expected a VPR-Bench tree with datasets/ and precomputed_matches/)")
    matches = _by_slug(root / "precomputed_matches", dataset, "dataset")
    gt_folder = _by_slug(root / "datasets", dataset, "dataset")
    available = technique_folders(matches)
    if not available:
        raise VprError(f"{matches}: no technique folder holds {MATCHES_FILE}")
    if techniques:
        chosen = []
        for name in techniques:
            tid = slugify(name, "technique")
            if tid not in available:
                raise VprError(f"unknown technique {name!r} under {matches}; it has: {', '.join(available)}")
            if tid not in chosen:
                chosen.append(tid)
    else:
        chosen = sorted(available)

    notes: list[str] = []
    matrices = []
    for tid in chosen:
        matrix, top1, query_ids = read_precomputed(available[tid] / MATCHES_FILE, available[tid].name)
        notes += stored_id_notes(tid, matrix.similarity, top1, query_ids)
        matrices.append(matrix)
    widths = {m.technique: m.similarity.shape[1] for m in matrices}
    if len(set(widths.values())) > 1:
        raise VprError(f"{matches}: techniques disagree on the number of references: {widths}")
    n_refs = next(iter(widths.values()))
    gt = vprbench_ground_truth(load_npy(gt_folder / GT_FILE), n_refs, str(gt_folder / GT_FILE))
    if replace_dataset is None:
        replace_dataset = not techniques
    return ingest(lake, matches.name, gt, matrices, source=str(root), replace_dataset=replace_dataset,
                  wait=wait, notes=notes, top_k=top_k, replace_names=replace_names)
