"""Plain numpy / pure-Python oracles for top-K storage (issue 9): selection, stats, bounded fusion."""

from __future__ import annotations

import numpy as np
from reference.fusion import EPS, SCALE, normalise


def ranking(row: np.ndarray) -> np.ndarray:
    """Ref ids in the toolkit's order: similarity desc, ties by ref id asc."""
    row = np.asarray(row, dtype=np.float32)
    return np.lexsort((np.arange(row.size), -row.astype(np.float64)))


def top_k_refs(row: np.ndarray, k: int) -> list[int]:
    """The K best ref ids of one query, ascending."""
    return sorted(int(r) for r in ranking(row)[:k])


def stats(row: np.ndarray, k: int | None) -> dict[str, float | int]:
    """score_stats of one query: count, min, max, kept, and the smallest kept similarity."""
    row = np.asarray(row, dtype=np.float32)
    kept = row.size if k is None else min(k, row.size)
    return {"n_refs": row.size, "n_stored": kept, "min_similarity": float(row.min()),
            "max_similarity": float(row.max()), "kth_similarity": float(row[ranking(row)[kept - 1]])}


def bounded_fusion(vectors: list[np.ndarray], k: int, eps: float = EPS) -> dict[str, object]:
    """Fusion of one query's vectors when each technique stores only its top K refs.

    Normalisation uses the full vector's min/max; a ref a technique left out counts eps
    (lower bound) or that technique's K-th normalised value (upper bound). Returns the
    lower-bound winner, its score, and the two exactness flags as fused_matches defines them.
    """
    n_refs = vectors[0].size
    eps_int = int(np.floor(eps * SCALE))
    lower = np.zeros(n_refs, dtype=np.int64)
    upper = np.zeros(n_refs, dtype=np.int64)
    present = np.zeros(n_refs, dtype=np.int64)
    for v in vectors:
        v = np.asarray(v, dtype=np.float32).astype(np.float64)
        values = np.floor(normalise(v, eps) * SCALE).astype(np.int64)
        stored = np.zeros(n_refs, dtype=bool)
        stored[top_k_refs(v, k)] = True
        kth_value = values[ranking(v)[min(k, n_refs) - 1]]
        lower += np.where(stored, values, eps_int)
        upper += np.where(stored, values, kth_value)
        present += stored
    candidates = present > 0
    best = lower[candidates].max()
    winner = int(np.flatnonzero(candidates & (lower == best))[0])
    exact = True
    for r in range(n_refs):
        if r == winner:
            continue
        if candidates[r]:
            if upper[r] > best or (upper[r] == best and r < winner):
                exact = False
        elif upper[r] >= best:  # refs stored by no technique must be beaten strictly
            exact = False
    return {"ref": winner, "score": int(best) / SCALE / len(vectors), "match_exact": exact,
            "score_exact": bool(present[winner] == len(vectors))}
