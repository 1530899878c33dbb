"""Plain-Python, per-query reference of SPEC 3 (evidence) and SPEC 4 (SwitchHit): the oracle.

Written straight from the SPEC text with loops and dicts, independent of the SQL and polars
code; arithmetic is done in the same order so that results agree to the last bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class Row:
    query_id: int
    top1_ref_id: int
    top1_score: float
    top2_score: float | None
    correct: bool


def folds_of(query_ids: list[int], k: int, order: str = "contiguous", seed: int = 0) -> dict[int, int]:
    """SPEC 4 folds: contiguous = array_split of the sorted ids; interleaved = position mod k;
    random = contiguous split of a seeded permutation of the positions."""
    ids = sorted(query_ids)
    n = len(ids)
    if order == "interleaved":
        return {q: i % k for i, q in enumerate(ids)}
    position = list(range(n))
    if order == "random":
        perm = np.random.default_rng(seed).permutation(n).tolist()
        position = [perm[i] for i in range(n)]
    sizes = [n // k + (1 if f < n % k else 0) for f in range(k)]
    block_of = []
    for f, size in enumerate(sizes):
        block_of += [f] * size
    return {q: block_of[position[i]] for i, q in enumerate(ids)}


def value_of(row: Row, evidence: str) -> float:
    if evidence == "margin":
        top2 = row.top1_score if row.top2_score is None else row.top2_score
        return float(row.top1_score) - float(top2)
    return float(row.top1_score)


def ratio(num: float, den: float) -> float:
    """x/0 = inf for x > 0, 0/0 = 1."""
    if den > 0:
        return num / den
    return math.inf if num > 0 else 1.0


@dataclass
class Model:
    """One technique's evidence model trained on some queries."""

    lo: float
    hi: float
    prior: float
    counts: list[tuple[int, int, int]]  # (X_b, W_b, Y_b) per bin
    lik: list[tuple[float, float] | None]  # (P(b|M), P(b|~M)) or None = no evidence
    post: list[float]


def fit(rows: list[Row], train: set[int], cfg) -> Model:
    train_rows = [r for r in rows if r.query_id in train]
    values = [value_of(r, cfg.evidence) for r in train_rows]
    lo, hi = min(values), max(values)
    n = len(train_rows)
    w = sum(1 for r in train_rows if r.correct)
    y = n - w
    prior = w / n
    counts = [[0, 0, 0] for _ in range(cfg.bins)]
    for r in train_rows:
        b = bin_of(value_of(r, cfg.evidence), lo, hi, cfg)
        counts[b][0] += 1
        counts[b][1 if r.correct else 2] += 1
    lik: list[tuple[float, float] | None] = []
    post = []
    for xb, wb, yb in counts:
        if cfg.likelihood == "thesis":
            pair = (wb / xb, yb / xb) if xb > 0 else None
        else:
            a, bins = cfg.alpha, cfg.bins
            dm, dmm = w + a * bins, y + a * bins
            pair = ((wb + a) / dm, (yb + a) / dmm) if dm > 0 and dmm > 0 else None
        lik.append(pair)
        if pair is None:
            post.append(prior)
        else:
            den = prior * pair[0] + (1.0 - prior) * pair[1]
            post.append(prior if den == 0.0 else prior * pair[0] / den)
    return Model(lo, hi, prior, [tuple(c) for c in counts], lik, post)


def bin_of(value: float, lo: float, hi: float, cfg) -> int:
    if cfg.calibration == "raw":
        z = value
    elif hi == lo:
        z = 0.0
    else:
        z = (value - lo) / (hi - lo)
    z = min(max(z, 0.0), 1.0)
    return min(int(math.floor(z * cfg.bins)), cfg.bins - 1)


def dataset_complementarity(ref_rows: list[Row], rows: list[Row], train: set[int]) -> float | None:
    """C_BA = T / (T + F) on the training queries: B = rows, A = ref_rows."""
    ok_a = {r.query_id: r.correct for r in ref_rows if r.query_id in train}
    ok_b = {r.query_id: r.correct for r in rows if r.query_id in train}
    m = [q for q in ok_a if not ok_a[q]]
    if not m:
        return None
    return sum(1 for q in m if ok_b[q]) / len(m)


def switchhit(data: dict[str, list[Row]], techniques: list[str], cfg) -> list[dict]:
    """SwitchHit of SPEC 4, one query at a time. Returns one dict per query (ascending id)."""
    ids = sorted(r.query_id for r in data[techniques[0]])
    folds = folds_of(ids, cfg.folds, cfg.fold_order, cfg.seed)
    by_q = {t: {r.query_id: r for r in data[t]} for t in techniques}
    models = {}
    for f in range(cfg.folds):
        train = {q for q in ids if folds[q] != f}
        models[f] = {t: fit(data[t], train, cfg) for t in techniques}
        models[f]["_train"] = train
    theta = cfg.threshold
    out = []
    for q in ids:
        f = folds[q]
        post, lik = {}, {}
        for t in techniques:
            m = models[f][t]
            b = bin_of(value_of(by_q[t][q], cfg.evidence), m.lo, m.hi, cfg)
            post[t], lik[t] = m.post[b], m.lik[b]
        pos = {t: i for i, t in enumerate(techniques)}

        def key(ref: str, cand: str, f=f, lik=lik) -> float | None:
            if cfg.ranking == "dataset":
                train = models[f]["_train"]
                return dataset_complementarity(data[ref], data[cand], train)
            la, lb = lik[ref] or (1.0, 1.0), lik[cand] or (1.0, 1.0)
            return ratio(la[0] * lb[0], la[1] * lb[1])

        primary = techniques[0]
        path, current = [primary], primary
        accepted = post[primary] > theta
        while not accepted and len(path) < len(techniques):
            untried = [t for t in techniques if t not in path]
            if cfg.order == "sequential":
                nxt = untried[0]
            else:
                ref = primary if cfg.reference == "primary" else current
                best, best_key = None, None
                for t in untried:  # strict > keeps the earlier technique on ties; None ranks last
                    k = key(ref, t)
                    if best is None or (k is not None and (best_key is None or k > best_key)):
                        best, best_key = t, k
                nxt = best
            path.append(nxt)
            current = nxt
            accepted = post[nxt] > theta
        if accepted:
            chosen = path[-1]
        else:
            chosen = max(path, key=lambda t: (post[t], -pos[t]))
        n_switches = len(path) - 1
        if n_switches == 0:
            run = 1
        elif cfg.order == "complementarity" and cfg.ranking == "query":
            run = len(techniques)
        else:
            run = len(path)
        row = by_q[chosen][q]
        out.append({"query_id": q, "fold": f, "path": path, "n_switches": n_switches, "chosen": chosen,
                    "top1_ref_id": row.top1_ref_id, "posterior": post[chosen], "correct": row.correct,
                    "techniques_run": run})
    return out
