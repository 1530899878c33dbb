"""Plain numpy oracles for score fusion, MPF selection and rescue analysis (SPEC 5)."""

from __future__ import annotations

import numpy as np

EPS = 0.001
SCALE = 2.0**40  # normalised values are floored to multiples of 2^-40 before summing (fusion.py)


def normalise(vector: np.ndarray, eps: float = EPS) -> np.ndarray:
    """D^ = max((D - min D) / (max D - min D) - eps, eps); a constant vector becomes eps."""
    d = np.asarray(vector, dtype=np.float64)
    lo, hi = d.min(), d.max()
    if hi > lo:
        return np.maximum((d - lo) / (hi - lo) - eps, eps)
    return np.full(d.shape, eps)


def fuse_vectors(vectors: list[np.ndarray], eps: float = EPS) -> tuple[int, float]:
    """(fused ref id, fused score) of one query's similarity vectors."""
    total = sum(np.floor(normalise(v, eps) * SCALE).astype(np.int64) for v in vectors)
    ref = int(np.argmax(total))  # the first maximum: lowest ref id
    return ref, int(total[ref]) / SCALE / len(vectors)


def fuse(matrices: dict[str, np.ndarray], selection: dict[int, list[str]], gt: list[list[int]],
         eps: float = EPS) -> dict[int, tuple[int, float, bool]]:
    """query -> (fused ref, fused score, correct) for the techniques selected per query."""
    out = {}
    for q, techniques in selection.items():
        ref, score = fuse_vectors([matrices[t][q] for t in sorted(set(techniques))], eps)
        out[q] = (ref, score, ref in gt[q])
    return out


def top1(matrix: np.ndarray) -> np.ndarray:
    """Per query, the argmax ref id (ties: lowest)."""
    return np.argmax(np.asarray(matrix), axis=1)


def mpf_choice(correct: dict[str, np.ndarray], folds: np.ndarray, size: int) -> dict[int, list[str]]:
    """fold -> the `size` techniques with the most correct training queries (ties: id ascending)."""
    out = {}
    for f in np.unique(folds):
        train = folds != f
        ranked = sorted(correct, key=lambda t: (-int(correct[t][train].sum()), t))
        out[int(f)] = ranked[:size]
    return out


def rescue_status(alone_correct: list[bool], fused_correct: bool) -> str:
    if fused_correct:
        return "kept" if any(alone_correct) else "rescued"
    return "lost" if any(alone_correct) else "missed"
