"""The `loop` contenders: per-query Python loops, as typical research code (VPR-Bench) evaluates.

One query at a time, numpy on that query's row (argsort, isin), plain Python for the
counting. SwitchHit, fusion and voting reuse the per-query oracles of tests/reference/,
which are exactly that style of code.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/reference is not installed

from tests.reference import fusion as ref_fusion  # noqa: E402
from tests.reference import switchhit as ref_switchhit  # noqa: E402
from tests.reference import voting as ref_voting  # noqa: E402


def technique_metrics(s: np.ndarray, gt: list[list[int]], ns: tuple[int, ...] = (5, 10, 20)) -> dict[str, float]:
    """Outcomes, R@N, mAP per query, then the PR curve threshold by threshold."""
    q = s.shape[0]
    correct, score, first_rank, aps = [], [], [], []
    for i in range(q):
        order = np.argsort(-s[i], kind="stable")
        top1 = int(order[0])
        correct.append(top1 in gt[i])
        score.append(float(s[i, top1]))
        if gt[i]:
            ranks = np.flatnonzero(np.isin(order, gt[i])) + 1
            first_rank.append(int(ranks[0]))
            aps.append(float(np.mean(np.arange(1, ranks.size + 1) / ranks)))
        else:
            first_rank.append(0)
    row: dict[str, float] = {"n_queries": float(q), "accuracy": sum(correct) / q}
    for n in ns:
        row[f"r_at_{n}"] = sum(1 for r in first_rank if 1 <= r <= n) / q
    row.update(pr_loop(correct, score))
    row["map"] = float(np.mean(aps)) if aps else math.nan
    return row


def pr_loop(correct: list[bool], score: list[float]) -> dict[str, float]:
    """The PR curve of SPEC 1 one threshold at a time, then AUC, PR0, RP100, EP, F1max."""
    c = np.array(correct, bool)
    sc = np.array(score, np.float64)
    base = int(c.sum())
    points = [(1.0, 0.0)]  # (precision, recall) from the highest threshold down
    for t in sorted(set(score), reverse=True):
        predicted = sc >= t
        tp = int((predicted & c).sum())
        points.append((tp / int(predicted.sum()), tp / base if base else math.nan))
    auc = sum((r1 - r0) * (p0 + p1) / 2 for (p0, r0), (p1, r1) in zip(points, points[1:], strict=False))
    pr0 = points[1][0]
    rp100 = 0.0 if pr0 < 1 else max(r for p, r in points[1:] if p == 1)
    f1 = [2 * p * r / (p + r) for p, r in points if p + r > 0 and not math.isnan(r)]
    return {"accuracy": float(c.mean()), "auc_pr": auc, "pr0": pr0, "rp100": rp100, "ep": (pr0 + rp100) / 2,
            "f1_max": max(f1) if f1 else math.nan}


def pair_table(correct: dict[str, list[bool]], matches: dict[str, list[int]]) -> dict[tuple[str, str], dict]:
    """Every ordered pair, counting query by query."""
    out = {}
    names = list(correct)
    for a in names:
        for b in names:
            if a == b:
                continue
            x = w = t = f = shared = 0
            for ca, cb, ma, mb in zip(correct[a], correct[b], matches[a], matches[b], strict=True):
                if ca and cb:
                    x += 1
                elif ca:
                    w += 1
                elif cb:
                    t += 1
                else:
                    f += 1
                shared += ma == mb
            y = len(correct[a])
            union = 2 * y - shared
            out[(a, b)] = {"both_correct": x, "primary_only": w, "secondary_only": t, "both_wrong": f,
                           "complementarity": t / (t + f) if t + f else math.nan, "mape": (t + w + x) / y,
                           "jaccard_overlap": shared / union if union else 0.0}
    return out


def switchhit_rows(top1_ref: np.ndarray, top1_score: np.ndarray, correct: np.ndarray) -> list:
    return [ref_switchhit.Row(q, int(top1_ref[q]), float(top1_score[q]), None, bool(correct[q]))
            for q in range(top1_ref.size)]


def switchhit(data: dict[str, list], runs: list[list[str]], cfg: object) -> list[list[dict]]:
    """The per-query SwitchHit oracle, run by run (each fits its own members' models)."""
    return [ref_switchhit.switchhit(data, run, cfg) for run in runs]


def fuse_query(rows: list[np.ndarray]) -> tuple[int, float]:
    return ref_fusion.fuse_vectors(rows)


def profile(rows: list[np.ndarray], k: int) -> ref_voting.Profile:
    """One query's profile, ballots by argsort of the row (as research code does it)."""
    p = ref_voting.Profile.__new__(ref_voting.Profile)
    p.k = k
    p.ballots = [[int(x) for x in np.argsort(-row, kind="stable")[:k]] for row in rows]
    p.conf = []
    for row in rows:
        d = row.astype(np.float64)
        lo, hi = d.min(), d.max()
        norm = np.maximum((d - lo) / (hi - lo) - ref_voting.EPS, ref_voting.EPS) if hi > lo else np.full(d.shape,
                                                                                                         ref_voting.EPS)
        p.conf.append(norm.astype(np.float32).astype(np.float64))
    p.candidates = sorted({c for b in p.ballots for c in b})
    return p


SCHEMES = {"plurality": ref_voting.plurality, "borda": ref_voting.borda,
           "condorcet": lambda p: ref_voting.condorcet(p)[0], "contingent": ref_voting.contingent,
           "irv": ref_voting.irv}
