"""Plain numpy oracle for sql/outcomes/outcomes.sql (SPEC 0)."""

from __future__ import annotations

import numpy as np


def ranking(row: np.ndarray) -> np.ndarray:
    """Ref ids ordered by similarity descending, ties by lowest ref id."""
    ids = np.arange(row.size)
    return np.lexsort((ids, -row.astype(np.float64)))


def outcomes_reference(sim: np.ndarray, gt: np.ndarray) -> dict[str, list]:
    """Per query: top1_ref_id, top1_score, top2_score (None if R = 1), correct, first_correct_rank."""
    sim = np.asarray(sim, dtype=np.float32)
    out: dict[str, list] = {k: [] for k in ("top1_ref_id", "top1_score", "top2_score", "correct", "first_correct_rank")}
    for q in range(sim.shape[0]):
        order = ranking(sim[q])
        top1 = int(order[0])
        hits = np.flatnonzero(gt[q][order])
        out["top1_ref_id"].append(top1)
        out["top1_score"].append(float(sim[q, top1]))
        out["top2_score"].append(float(sim[q, order[1]]) if order.size > 1 else None)
        out["correct"].append(bool(gt[q, top1]))
        out["first_correct_rank"].append(int(hits[0]) + 1 if hits.size else None)
    return out
