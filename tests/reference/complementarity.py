"""Plain numpy oracles for complementarity, bounds, k-way oracles (SPEC 2) and McNemar (SPEC 7).

`correct` is a Q x n boolean matrix (queries x techniques), `matches` a Q x n int matrix of
proposed top-1 ref ids; technique j is column j.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy.stats import binomtest


def top1(similarity: np.ndarray) -> np.ndarray:
    """argmax per row, ties to the lowest ref id (numpy's argmax takes the first maximum)."""
    return np.argmax(similarity, axis=1)


def correct_from(similarity: np.ndarray, gt: list[list[int]]) -> np.ndarray:
    m = top1(similarity)
    return np.array([int(m[q]) in set(gt[q]) for q in range(len(gt))], dtype=bool)


def pair(a: np.ndarray, b: np.ndarray, match_a: np.ndarray, match_b: np.ndarray) -> dict[str, float]:
    """All SPEC 2 pair statistics for primary a, secondary b (aligned boolean outcome arrays)."""
    x = int(np.sum(a & b))
    w = int(np.sum(a & ~b))
    t = int(np.sum(~a & b))
    f = int(np.sum(~a & ~b))
    y = len(a)
    shared = int(np.sum(match_a == match_b))
    union = len(match_a) + len(match_b) - shared
    jac = shared / union if union else 0.0
    return {
        "both_correct": x, "primary_only": w, "secondary_only": t, "both_wrong": f, "n_queries": y,
        "complementarity": t / (t + f) if t + f else math.nan,
        "mape": (t + w + x) / y,
        "jaccard_overlap": jac,
        "jaccard_distance": 1.0 - jac,
        "jaccard_undefined": union == 0,
    }


def all_pairs(correct: np.ndarray, matches: np.ndarray, names: list[str]) -> dict[tuple[str, str], dict[str, float]]:
    n = correct.shape[1]
    return {
        (names[i], names[j]): pair(correct[:, i], correct[:, j], matches[:, i], matches[:, j])
        for i in range(n) for j in range(n) if i != j
    }


def bounds(values: list[float]) -> tuple[float, float, float]:
    """(min, median, max) of the defined (non-NaN) values; NaNs when none is defined."""
    v = np.array([x for x in values if not math.isnan(x)], dtype=np.float64)
    if v.size == 0:
        return (math.nan, math.nan, math.nan)
    return (float(v.min()), float(np.median(v)), float(v.max()))


def oracle_accuracy(correct: np.ndarray, subset: tuple[int, ...]) -> float:
    return float(np.any(correct[:, list(subset)], axis=1).mean())


def best_oracle(correct: np.ndarray, k: int) -> tuple[float, list[tuple[int, ...]]]:
    """Best k-way oracle accuracy by brute force, and every subset reaching it (lexicographic)."""
    accs = {s: oracle_accuracy(correct, s) for s in itertools.combinations(range(correct.shape[1]), k)}
    best = max(accs.values())
    return best, [s for s, a in accs.items() if a == best]


def mcnemar(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    sf = int(np.sum(a & ~b))
    fs = int(np.sum(~a & b))
    z = (sf - fs) / math.sqrt(sf + fs) if sf + fs else 0.0
    p = binomtest(sf, sf + fs, 0.5).pvalue if sf + fs else 1.0
    return {"n_first_only": sf, "n_second_only": fs, "z": z, "p_value": float(p), "significant": p < 0.05,
            "z_significant": abs(z) >= 1.96}


def holm(p: list[float]) -> list[float]:
    """Holm's step-down adjustment written out: the i-th smallest p (1-based) becomes
    min(1, max over j <= i of (m - j + 1) p_(j))."""
    m = len(p)
    order = sorted(range(m), key=lambda i: p[i])
    out = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order, start=1):
        running = max(running, (m - rank + 1) * p[i])
        out[i] = min(1.0, running)
    return out
