"""Plain numpy oracles for the metrics of SPEC section 1 (one small function per metric).

Undefined values are NaN, as in the library. Ranked lists order references by similarity
descending, ties by lowest ref id.
"""

from __future__ import annotations

import numpy as np


def ranked_refs(sim: np.ndarray) -> np.ndarray:
    """Per query, the ref ids from best to worst (similarity desc, ref id asc)."""
    sim = np.asarray(sim)
    ids = np.broadcast_to(np.arange(sim.shape[1]), sim.shape)
    return np.lexsort((ids, -sim), axis=-1)


def first_correct_rank(sim: np.ndarray, gt: list[list[int]]) -> np.ndarray:
    """1-based rank of the best-ranked GT ref per query; 0 when GT is empty."""
    order = ranked_refs(sim)
    return np.array([next((k + 1 for k, r in enumerate(row) if r in set(g)), 0) for row, g in zip(order, gt, strict=True)])


def top1(sim: np.ndarray, gt: list[list[int]]) -> tuple[np.ndarray, np.ndarray]:
    """(correct, top-1 score) per query: argmax with ties to the lowest ref id."""
    m = np.argmax(sim, axis=1)  # numpy's argmax returns the first maximum
    correct = np.array([int(m[q]) in set(g) for q, g in enumerate(gt)], dtype=bool)
    return correct, sim[np.arange(sim.shape[0]), m].astype(np.float64)


def recall_at_n(sim: np.ndarray, gt: list[list[int]], n: int) -> float:
    """Fraction of all queries with a GT ref among the top n."""
    rank = first_correct_rank(sim, gt)
    return float(np.mean((rank >= 1) & (rank <= n)))


def pr_curve(correct: np.ndarray, score: np.ndarray, base: int | None = None) -> tuple[np.ndarray, ...]:
    """(thresholds asc, precision, recall), the final point (nan, 1, 0) last; base defaults to correct.sum()."""
    correct, score = np.asarray(correct, bool), np.asarray(score, float)
    base = int(correct.sum()) if base is None else base
    t = np.unique(score)
    tp = np.array([(correct & (score >= x)).sum() for x in t], dtype=float)
    pp = np.array([(score >= x).sum() for x in t], dtype=float)
    recall = np.append(tp / base, 0.0) if base > 0 else np.full(t.size + 1, np.nan)
    return np.append(t, np.nan), np.append(tp / pp, 1.0), recall


def pr_summary(correct: np.ndarray, score: np.ndarray, base: int | None = None) -> dict[str, float]:
    """accuracy, auc_pr, pr0, rp100, ep, f1_max from the reference curve."""
    t, p, r = pr_curve(correct, score, base)
    auc = float(np.sum((r[:-1] - r[1:]) * (p[:-1] + p[1:]) / 2))  # trapezoids, recall decreasing
    pr0 = float(p[-2])  # the highest real threshold is the last before the final point
    rp100 = 0.0 if pr0 < 1 else float(np.max(r[:-1][p[:-1] == 1]))
    with np.errstate(invalid="ignore", divide="ignore"):
        f1 = 2 * p * r / (p + r)
    f1 = f1[np.isfinite(f1)]
    return {"accuracy": float(np.mean(correct)), "auc_pr": auc, "pr0": pr0, "rp100": rp100,
            "ep": (pr0 + rp100) / 2, "f1_max": float(f1.max()) if f1.size else float("nan")}


def average_precision(sim_row: np.ndarray, gt_refs: list[int]) -> float:
    """AP of one query's full ranked list with relevant set gt_refs (non-empty)."""
    relevant = np.isin(ranked_refs(sim_row[None, :])[0], gt_refs)
    ranks = np.flatnonzero(relevant) + 1
    return float(np.mean(np.arange(1, ranks.size + 1) / ranks))


def mean_average_precision(sim: np.ndarray, gt: list[list[int]]) -> float:
    aps = [average_precision(sim[q], g) for q, g in enumerate(gt) if len(g)]
    return float(np.mean(aps)) if aps else float("nan")


def technique_row(sim: np.ndarray, gt: list[list[int]], recall_base: str = "all") -> dict[str, float]:
    """Every column of `vpr metrics` but the technique id, for one similarity matrix."""
    correct, score = top1(sim, gt)
    base = sum(1 for g in gt if len(g)) if recall_base == "queries" else None
    row: dict[str, float] = {"n_queries": sim.shape[0], **pr_summary(correct, score, base)}
    row.update({f"r_at_{n}": recall_at_n(sim, gt, n) for n in (5, 10, 20)})
    row["map"] = mean_average_precision(sim, gt)
    return row
