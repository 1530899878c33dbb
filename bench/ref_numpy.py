"""Vectorised numpy references of the benchmarked statistics: the `numpy` contenders.

Whole-array operations over every query at once (loops only over techniques, folds, runs
or IRV rounds), following SPEC.md to the tie-break, so their results can be checked equal
to ours before timing. tests/reference/ holds per-query oracles written for clarity; these
are written for speed.
"""

from __future__ import annotations

import math

import numpy as np

EPS = 0.001
SCALE = 2.0**40  # fusion floors normalised values to multiples of 2^-40 (vpr_analytics.analytics.fusion)

# ---------------------------------------------------------------- outcomes and metrics (SPEC 0, 1)


def outcomes(s: np.ndarray, g: np.ndarray) -> dict[str, np.ndarray]:
    """top1_ref_id, top1_score, top2_score, correct, first_correct_rank (0 = empty GT) per query."""
    q, r = s.shape
    rows = np.arange(q)
    top1 = np.argmax(s, axis=1)  # the first maximum: lowest ref id
    top1_score = s[rows, top1]
    rest = s.copy()
    rest[rows, top1] = -np.inf
    top2 = rest.max(axis=1) if r > 1 else np.full(q, np.nan, np.float32)
    has = g.any(axis=1)
    gt_ref = np.argmax(np.where(g, s, -np.inf), axis=1)
    gval = s[rows, gt_ref][:, None]
    above = (s > gval).sum(axis=1) + ((s == gval) & (np.arange(r) < gt_ref[:, None])).sum(axis=1)
    return {"top1_ref_id": top1, "top1_score": top1_score, "top2_score": top2, "correct": g[rows, top1],
            "first_correct_rank": np.where(has, 1 + above, 0)}


def pr_metrics(correct: np.ndarray, score: np.ndarray, base: int | None = None) -> dict[str, float]:
    """accuracy, auc_pr, pr0, rp100, ep, f1_max of SPEC 1 (sklearn's curve) from sorted scores."""
    correct = np.asarray(correct, bool)
    score = np.asarray(score, np.float64)
    base = int(correct.sum()) if base is None else base
    order = np.argsort(-score, kind="stable")
    ss, yy = score[order], correct[order]
    last = np.r_[np.flatnonzero(np.diff(ss) != 0), ss.size - 1]  # last position of each distinct score
    tp = np.cumsum(yy)[last].astype(np.float64)
    precision = tp / (last + 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        recall = tp / base if base else np.full(tp.size, np.nan)
    # threshold descending, the final point (recall 0, precision 1) first
    p = np.r_[1.0, precision]
    rc = np.r_[0.0, recall]
    auc = float(np.sum(np.diff(rc) * (p[1:] + p[:-1]) / 2))
    pr0 = float(precision[0])
    rp100 = 0.0 if pr0 < 1 else float(np.max(recall[precision == 1]))
    with np.errstate(invalid="ignore", divide="ignore"):
        f1 = 2 * p * rc / (p + rc)
    f1 = f1[np.isfinite(f1)]
    return {"accuracy": float(correct.mean()), "auc_pr": auc, "pr0": pr0, "rp100": rp100, "ep": (pr0 + rp100) / 2,
            "f1_max": float(f1.max()) if f1.size else math.nan}


def mean_average_precision(s: np.ndarray, gq: np.ndarray, gr: np.ndarray, block: int = 1 << 23) -> float:
    """mAP over queries with GT: the rank of every GT pair in its query's ranking, then AP per query."""
    r = s.shape[1]
    ranks = np.empty(gq.size, np.int64)
    step = max(1, block // r)
    ids = np.arange(r)
    for a in range(0, gq.size, step):
        qi, ri = gq[a:a + step], gr[a:a + step]
        rows = s[qi]
        val = rows[np.arange(qi.size), ri][:, None]
        ranks[a:a + step] = 1 + (rows > val).sum(axis=1) + ((rows == val) & (ids < ri[:, None])).sum(axis=1)
    order = np.lexsort((ranks, gq))
    qs, rk = gq[order], ranks[order]
    start = np.searchsorted(qs, qs, side="left")
    hits_so_far = np.arange(qs.size) - start + 1
    uq, counts = np.unique(qs, return_counts=True)
    ap = np.bincount(np.searchsorted(uq, qs), weights=hits_so_far / rk) / counts
    return float(ap.mean()) if ap.size else math.nan


def technique_metrics(o: dict[str, np.ndarray], s: np.ndarray, gq: np.ndarray, gr: np.ndarray,
                      ns: tuple[int, ...] = (5, 10, 20)) -> dict[str, float]:
    """Every column of `technique_metrics` for one technique, from its outcomes and matrix."""
    rank = o["first_correct_rank"]
    row = {"n_queries": float(rank.size), **pr_metrics(o["correct"], o["top1_score"])}
    row.update({f"r_at_{n}": float(((rank >= 1) & (rank <= n)).mean()) for n in ns})
    row["map"] = mean_average_precision(s, gq, gr)
    return row


# ---------------------------------------------------------------- complementarity (SPEC 2)


def pair_table(correct: np.ndarray, matches: np.ndarray) -> dict[str, np.ndarray]:
    """All ordered pairs at once from Q x T outcome and match matrices: T x T arrays."""
    c = correct.astype(np.int64)
    q = c.shape[0]
    x = c.T @ c
    n = c.sum(axis=0)
    w = n[:, None] - x
    t = n[None, :] - x
    f = q - x - w - t
    shared = (matches[:, :, None] == matches[:, None, :]).sum(axis=0)
    union = 2 * q - shared
    with np.errstate(invalid="ignore", divide="ignore"):
        comp = np.where(t + f > 0, t / np.maximum(t + f, 1), np.nan)
        jac = np.where(union > 0, shared / np.maximum(union, 1), 0.0)
    return {"both_correct": x, "primary_only": w, "secondary_only": t, "both_wrong": f, "complementarity": comp,
            "mape": (t + w + x) / q, "jaccard_overlap": jac}


# ---------------------------------------------------------------- evidence and SwitchHit (SPEC 3, 4)


def contiguous_folds(q: int, k: int) -> np.ndarray:
    fold = np.empty(q, np.int64)
    for f, part in enumerate(np.array_split(np.arange(q), k)):
        fold[part] = f
    return fold


def evidence(value: np.ndarray, correct: np.ndarray, fold: np.ndarray, k: int, bins: int = 10,
             alpha: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per query (each from the model of the other folds): posterior, P(b|M), P(b|not M); SPEC 3
    defaults (minmax calibration, bayes likelihood)."""
    v = value.astype(np.float64)
    post, lm, lnm = (np.empty(v.size) for _ in range(3))
    for f in range(k):
        train, test = fold != f, fold == f
        tv, tc = v[train], correct[train]
        lo, hi = tv.min(), tv.max()

        def bin_of(x: np.ndarray, lo: float = lo, hi: float = hi) -> np.ndarray:
            z = (x - lo) / (hi - lo) if hi != lo else np.zeros_like(x)
            return np.minimum(np.floor(np.clip(z, 0.0, 1.0) * bins), bins - 1).astype(np.int64)

        btrain = bin_of(tv)
        wb = np.bincount(btrain[tc], minlength=bins)
        yb = np.bincount(btrain[~tc], minlength=bins)
        w, y = int(tc.sum()), int((~tc).sum())
        prior = w / tc.size
        pm = (wb + alpha) / (w + alpha * bins)
        pn = (yb + alpha) / (y + alpha * bins)
        den = prior * pm + (1.0 - prior) * pn
        with np.errstate(invalid="ignore", divide="ignore"):
            pb = np.where(den == 0.0, prior, prior * pm / den)
        b = bin_of(v[test])
        post[test], lm[test], lnm[test] = pb[b], pm[b], pn[b]
    return post, lm, lnm


def safe_ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """x / 0 = inf for x > 0, 0 / 0 = 1 (SPEC 4 edge rule)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.where(num > 0, np.inf, 1.0))


def switchhit(runs: np.ndarray, post: np.ndarray, lm: np.ndarray, lnm: np.ndarray,
              theta: float = 0.5) -> np.ndarray:
    """Chosen member position per (run, query) for runs (n_runs x m technique indices, primary
    first): SPEC 4 with query-level ranking against the primary; T x Q evidence arrays."""
    p = post[runs]  # n_runs x m x Q
    prim = runs[:, :1]
    key = safe_ratio(lm[prim] * lm[runs[:, 1:]], lnm[prim] * lnm[runs[:, 1:]])  # n_runs x (m-1) x Q
    m = runs.shape[1]
    pos = np.broadcast_to(np.arange(1, m)[None, :, None], key.shape)
    alt_order = np.lexsort((pos, -key), axis=1) + 1  # by key desc, ties by input position
    tried = np.concatenate([np.zeros((runs.shape[0], 1, p.shape[2]), np.int64), alt_order], axis=1)
    p_tried = np.take_along_axis(p, tried, axis=1)
    ok = p_tried > theta
    first_ok = np.argmax(ok, axis=1)
    accepted = ok.any(axis=1)
    chosen_accept = np.take_along_axis(tried, first_ok[:, None, :], axis=1)[:, 0, :]
    return np.where(accepted, chosen_accept, np.argmax(p, axis=1))  # argmax: first = earliest in input order


# ---------------------------------------------------------------- fusion (SPEC 5)


def normalised_units(s: np.ndarray, eps: float = EPS) -> np.ndarray:
    """Per row, floor(D^ * 2^40) as int64 (the fusion's exact integer sums)."""
    d = s.astype(np.float64)
    lo = d.min(axis=1, keepdims=True)
    hi = d.max(axis=1, keepdims=True)
    span = hi - lo
    with np.errstate(invalid="ignore", divide="ignore"):
        norm = np.where(span > 0, np.maximum((d - lo) / np.where(span > 0, span, 1.0) - eps, eps), eps)
    return np.floor(norm * SCALE).astype(np.int64)


def fuse(units: list[np.ndarray], selected: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(fused ref, fused score) per query; selected is T x Q bool over the techniques of `units`."""
    total = np.zeros(units[0].shape, np.int64)
    for t, u in enumerate(units):
        total += np.where(selected[t][:, None], u, 0)
    ref = np.argmax(total, axis=1)
    best = total[np.arange(total.shape[0]), ref]
    return ref, best / SCALE / selected.sum(axis=0)


# ---------------------------------------------------------------- voting (SPEC 6)


class Ballots:
    """The profile of every query at once: ballots (Q x V x K ref ids), confidences (V x Q x R)."""

    def __init__(self, mats: list[np.ndarray], k: int):
        self.k = k
        self.ballot = np.stack([np.argsort(-m, axis=1, kind="stable")[:, :k] for m in mats], axis=1)
        q, v, _ = self.ballot.shape
        r = mats[0].shape[1]
        self.summed = np.zeros((q, r))
        for m in mats:
            self.summed += confidence(m).astype(np.float64)
        self.q, self.v, self.r = q, v, r
        self.rows = np.arange(q)[:, None, None]
        self.on = np.zeros((q, r), bool)
        self.on[self.rows[:, :, 0], self.ballot.reshape(q, -1)] = True

    def tally(self, weights: np.ndarray) -> np.ndarray:
        """Q x R sums of weights[k] over ballot positions k (weights broadcast over voters)."""
        out = np.zeros((self.q, self.r))
        np.add.at(out, (np.broadcast_to(self.rows, self.ballot.shape), self.ballot),
                  np.broadcast_to(weights, self.ballot.shape))
        return out

    def first_preferences(self) -> np.ndarray:
        return self.tally(np.r_[1.0, np.zeros(self.k - 1)])

    def borda(self) -> np.ndarray:
        return self.tally(np.arange(self.k, 0, -1, dtype=np.float64))

    def best_rank(self) -> np.ndarray:
        best = np.full((self.q, self.r), self.k, np.int64)
        np.minimum.at(best, (np.broadcast_to(self.rows, self.ballot.shape), self.ballot),
                      np.broadcast_to(np.arange(self.k), self.ballot.shape))
        return best


def confidence(m: np.ndarray) -> np.ndarray:
    """SPEC 5 normalisation per row, in double, stored as float32 (as voting/ballots.sql)."""
    d = m.astype(np.float64)
    lo, hi = d.min(axis=1, keepdims=True), d.max(axis=1, keepdims=True)
    span = hi - lo
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.where(span > 0, np.maximum((d - lo) / np.where(span > 0, span, 1.0) - EPS, EPS), EPS)
    return c.astype(np.float32)


def lex_argmax(mask: np.ndarray, *keys: np.ndarray) -> np.ndarray:
    """Per row, the lowest column among `mask` maximising keys lexicographically (Q x R arrays)."""
    keep = mask.copy()
    for key in keys:
        best = np.where(keep, key, -np.inf).max(axis=1, keepdims=True)
        keep &= key == best
    return np.argmax(keep, axis=1)


def plurality(b: Ballots) -> np.ndarray:
    return lex_argmax(b.on, b.first_preferences(), b.summed)


def borda(b: Ballots) -> np.ndarray:
    return lex_argmax(b.on, b.borda(), -b.best_rank().astype(np.float64), b.summed)


def _candidate_ranks(b: Ballots) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cands Q x C padded with -1, valid Q x C, rank Q x V x C with k for off-ballot)."""
    flat = b.ballot.reshape(b.q, -1)
    srt = np.sort(flat, axis=1)
    first = np.ones_like(srt, bool)
    first[:, 1:] = srt[:, 1:] != srt[:, :-1]
    n = first.sum(axis=1)
    c = int(n.max())
    cands = np.full((b.q, c), -1, np.int64)
    slot = np.cumsum(first, axis=1) - 1
    cands[np.broadcast_to(np.arange(b.q)[:, None], srt.shape)[first], slot[first]] = srt[first]
    valid = cands >= 0
    rank = np.full((b.q, b.v, c), b.k, np.int64)
    # slot of each ballot entry: candidates are sorted per query, padded with r, and offset per
    # query so that one global searchsorted finds every entry
    offset = (np.arange(b.q) * (b.r + 1))[:, None]
    keyed = (np.where(valid, cands, b.r) + offset).reshape(-1)
    hits = (np.searchsorted(keyed, (b.ballot + offset[:, :, None]).reshape(-1)).reshape(b.ballot.shape)
            - (np.arange(b.q) * c)[:, None, None])
    rank[np.arange(b.q)[:, None, None], np.arange(b.v)[None, :, None], hits] = np.arange(b.k)[None, None, :]
    return cands, valid, rank


def condorcet(b: Ballots) -> tuple[np.ndarray, np.ndarray]:
    """(winner, has a true Condorcet winner) per query; fallback Copeland -> Borda -> lowest id."""
    cands, valid, rank = _candidate_ranks(b)
    m = (rank[:, :, :, None] < rank[:, :, None, :]).sum(axis=1)  # Q x C x C
    beats = (m > np.swapaxes(m, 1, 2)) & valid[:, None, :] & valid[:, :, None]
    others = valid.sum(axis=1)[:, None] - 1
    wins = beats.sum(axis=2)
    cw = (wins == others) & valid
    has = cw.any(axis=1)
    idx = np.where(valid, cands, 0)
    borda = np.take_along_axis(b.borda(), idx, axis=1)
    slot = lex_argmax(valid, wins.astype(np.float64), borda)  # cands ascending: first = lowest id
    slot = np.where(has, np.argmax(cw, axis=1), slot)
    return cands[np.arange(b.q), slot], has


def contingent(b: Ballots) -> np.ndarray:
    fp = b.first_preferences()
    majority = 2 * fp > b.v
    has_major = majority.any(axis=1)
    a = lex_argmax(b.on, fp, b.summed)
    mask2 = b.on.copy()
    mask2[np.arange(b.q), a] = False
    c = lex_argmax(mask2, fp, b.summed)
    onballot_a = b.ballot == a[:, None, None]
    onballot_c = b.ballot == c[:, None, None]
    ra = np.where(onballot_a.any(axis=2), np.argmax(onballot_a, axis=2), b.k)
    rc = np.where(onballot_c.any(axis=2), np.argmax(onballot_c, axis=2), b.k)
    va = (ra < rc).sum(axis=1)
    vc = (rc < ra).sum(axis=1)
    rows = np.arange(b.q)
    sa, sc = b.summed[rows, a], b.summed[rows, c]
    a_wins = (va > vc) | ((va == vc) & ((sa > sc) | ((sa == sc) & (a < c))))
    runoff = np.where(a_wins, a, c)
    return np.where(has_major, np.argmax(majority, axis=1), runoff)


def irv(b: Ballots) -> np.ndarray:
    """Instant runoff, one elimination per round for every undecided query at once."""
    cands, valid, rank = _candidate_ranks(b)
    q, c = valid.shape
    idx = np.where(valid, cands, 0)
    rows = np.arange(q)
    borda = np.take_along_axis(b.borda(), idx, axis=1)
    summed = np.take_along_axis(b.summed, idx, axis=1)
    remaining = valid.copy()
    winner = np.full(q, -1, np.int64)
    open_ = np.ones(q, bool)
    slots = np.broadcast_to(np.arange(c), (q, c))
    for _ in range(c + 1):
        if not open_.any():
            break
        r_eff = np.where(remaining[:, None, :], rank, b.k)  # Q x V x C
        top = np.argmin(r_eff, axis=2)
        active = np.take_along_axis(r_eff, top[:, :, None], axis=2)[:, :, 0] < b.k
        votes = np.zeros((q, c))
        np.add.at(votes, (np.broadcast_to(rows[:, None], top.shape)[active], top[active]), 1.0)
        n_active = active.sum(axis=1)
        major = (2 * votes > n_active[:, None]) & remaining
        single = remaining.sum(axis=1) == 1
        done = open_ & (major.any(axis=1) | single)
        pick = np.where(major.any(axis=1), np.argmax(major, axis=1), np.argmax(remaining, axis=1))
        winner[done] = cands[rows[done], pick[done]]
        open_ &= ~done
        # loser: fewest votes -> lowest Borda -> lowest summed confidence -> highest ref id
        loser = lex_argmax(remaining, -votes, -borda, -summed, slots.astype(np.float64))
        remaining[rows[open_], loser[open_]] = False
    return winner


# ---------------------------------------------------------------- sequence matching (SPEC 13)


def seq_normalised(s: np.ndarray, how: str) -> np.ndarray:
    """Per-query minmax, zscore (population sd) or none, in float64; a constant row becomes 0."""
    s = s.astype(np.float64)
    if how == "none":
        return s
    lo, hi = s.min(axis=1, keepdims=True), s.max(axis=1, keepdims=True)
    const = hi == lo
    if how == "minmax":
        n = (s - lo) / np.where(const, 1.0, hi - lo)
    else:
        n = (s - s.mean(axis=1, keepdims=True)) / np.where(const, 1.0, s.std(axis=1, keepdims=True))
    return np.where(const, 0.0, n)


def seq_scores_shifted(s: np.ndarray, length: int, velocities: list[float] | tuple[float, ...],
                       how: str = "minmax") -> np.ndarray:
    """seq_S by shifted-array sums: per velocity, add N shifted by (k, o) into a sum and a count
    of valid terms (Q x R float64 each), then take the max of sum / count over velocities."""
    n = seq_normalised(s, how)
    q_n, r_n = n.shape
    h = (length - 1) // 2
    best = np.full((q_n, r_n), -np.inf)
    for v in velocities:
        total = np.zeros((q_n, r_n))
        count = np.zeros((q_n, r_n))
        for k in range(-h, h + 1):
            o = math.floor(v * k + 0.5)
            q0, q1 = max(0, -k), min(q_n, q_n - k)  # cells q with 0 <= q + k < Q
            r0, r1 = max(0, -o), min(r_n, r_n - o)
            if q0 >= q1 or r0 >= r1:
                continue
            total[q0:q1, r0:r1] += n[q0 + k:q1 + k, r0 + o:r1 + o]
            count[q0:q1, r0:r1] += 1
        with np.errstate(invalid="ignore", divide="ignore"):
            best = np.maximum(best, np.where(count > 0, total / np.maximum(count, 1), -np.inf))
    return best
