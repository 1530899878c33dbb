"""Plain-Python oracles of the voting schemes of SPEC 6, one query (profile) at a time.

Written as literally as possible from the SPEC text, with none of the set-based shortcuts
of the SQL (IRV eliminates one candidate per round, zero-vote ones included; Condorcet
builds the full pairwise matrix).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

import numpy as np

EPS = 0.001
INF = float("inf")


def confidence(vector: Sequence[float]) -> list[float]:
    """SPEC 5 normalisation of one voter's similarity vector, computed in double, stored as float32."""
    d = np.asarray(vector, dtype=np.float32).astype(np.float64)
    lo, hi = d.min(), d.max()
    norm = np.maximum((d - lo) / (hi - lo) - EPS, EPS) if hi > lo else np.full(d.shape, EPS)
    return [float(x) for x in norm.astype(np.float32)]


def ballot(vector: Sequence[float], k: int) -> list[int]:
    """Top-k ref ids by similarity (float32, as stored), ties to the lowest ref id."""
    v = np.asarray(vector, dtype=np.float32)
    return sorted(range(len(v)), key=lambda r: (-float(v[r]), r))[:k]


class Profile:
    """One query: the voters' similarity vectors, their ballots and confidences."""

    def __init__(self, sims: Sequence[Sequence[float]], k: int):
        self.k = k
        self.ballots = [ballot(v, k) for v in sims]
        self.conf = [confidence(v) for v in sims]
        self.candidates = sorted({c for b in self.ballots for c in b})

    @property
    def n_voters(self) -> int:
        return len(self.ballots)

    def summed_confidence(self, c: int) -> float:
        # sum over ALL voters of their confidence for c (off-ballot voters included)
        return sum(conf[c] for conf in self.conf)

    def score(self, c: int) -> float:
        return self.summed_confidence(c) / self.n_voters

    def rank(self, v: int, c: int) -> float:
        b = self.ballots[v]
        return b.index(c) if c in b else INF

    def first_preferences(self, weights: Sequence[float] | None = None) -> dict[int, float]:
        w = weights or [1] * self.n_voters
        out = dict.fromkeys(self.candidates, 0)
        for v, b in enumerate(self.ballots):
            out[b[0]] += w[v]
        return out

    def borda(self, weights: Sequence[float] | None = None) -> dict[int, float]:
        w = weights or [1] * self.n_voters
        out = dict.fromkeys(self.candidates, 0)
        for v, b in enumerate(self.ballots):
            for r, c in enumerate(b):
                out[c] += w[v] * (self.k - r)
        return out

    def best_rank(self, c: int) -> float:
        return min(self.rank(v, c) for v in range(self.n_voters))


def plurality(p: Profile, weights: Sequence[float] | None = None) -> int:
    fp = p.first_preferences(weights)
    return max(p.candidates, key=lambda c: (fp[c], p.summed_confidence(c), -c))


def borda(p: Profile, weights: Sequence[float] | None = None) -> int:
    pts = p.borda(weights)
    return max(p.candidates, key=lambda c: (pts[c], -p.best_rank(c), p.summed_confidence(c), -c))


def pairwise(p: Profile) -> dict[tuple[int, int], int]:
    """M[i, j] = voters ranking i above j (off-ballot ranks below everything on the ballot)."""
    return {(i, j): sum(p.rank(v, i) < p.rank(v, j) for v in range(p.n_voters))
            for i in p.candidates for j in p.candidates if i != j}


def condorcet_winner(p: Profile) -> int | None:
    m = pairwise(p)
    for i in p.candidates:
        if all(m[i, j] > m[j, i] for j in p.candidates if j != i):
            return i
    return None


def condorcet(p: Profile) -> tuple[int, bool]:
    """(winner, whether it is a true Condorcet winner); fallback Copeland -> Borda -> lowest id."""
    cw = condorcet_winner(p)
    if cw is not None:
        return cw, True
    m = pairwise(p)
    wins = {i: sum(m[i, j] > m[j, i] for j in p.candidates if j != i) for i in p.candidates}
    pts = p.borda()
    return max(p.candidates, key=lambda c: (wins[c], pts[c], -c)), False


def contingent(p: Profile) -> int:
    fp = p.first_preferences()
    for c in p.candidates:
        if 2 * fp[c] > p.n_voters:
            return c
    a, b = sorted(p.candidates, key=lambda c: (-fp[c], -p.summed_confidence(c), c))[:2]
    votes = Counter()
    for v in range(p.n_voters):
        ra, rb = p.rank(v, a), p.rank(v, b)
        if ra == rb == INF:
            continue  # exhausted
        votes[a if ra < rb else b] += 1
    return max((a, b), key=lambda c: (votes[c], p.summed_confidence(c), -c))


def irv(p: Profile) -> int:
    pts = p.borda()
    remaining = set(p.candidates)
    while True:
        votes = dict.fromkeys(remaining, 0)
        active = 0
        for b in p.ballots:
            top = next((c for c in b if c in remaining), None)
            if top is not None:
                votes[top] += 1
                active += 1
        for c in remaining:
            if 2 * votes[c] > active:
                return c
        if len(remaining) == 1:
            return next(iter(remaining))
        loser = min(remaining, key=lambda c: (votes[c], pts[c], p.summed_confidence(c), -c))
        remaining.remove(loser)


def winners(p: Profile) -> dict[str, int]:
    """Winner of every thesis scheme for the profile."""
    return {"plurality": plurality(p), "borda": borda(p), "condorcet": condorcet(p)[0],
            "contingent": contingent(p), "irv": irv(p)}


# ---- harness: run the set-based implementation on profiles given as similarity arrays ----

def profiles_to_matrices(profiles: Sequence[np.ndarray]) -> dict[str, np.ndarray]:
    """Q profiles of shape V x R -> one Q x R matrix per voter t0, t1, ... (query q = profile q)."""
    arr = np.asarray(profiles, dtype=np.float64)
    return {f"t{v}": arr[:, v, :] for v in range(arr.shape[1])}


def set_based(make_lake, profiles: Sequence[np.ndarray], k: int, schemes: Sequence[str], **config) -> dict:
    """{(query_id, scheme): decision row} from vote_decisions on a lake built from `profiles`."""
    from vpr_analytics.analytics.voting import VoteConfig, vote_decisions
    from vpr_analytics.engine import Engine

    matrices = profiles_to_matrices(profiles)
    lake = make_lake("toy", matrices, [[0]] * len(profiles))
    with Engine(lake.root) as engine:
        decisions = vote_decisions(engine, "toy", list(matrices), list(schemes), VoteConfig(top_k=k, **config))
    return {(r["query_id"], r["scheme"]): r for r in decisions.to_dicts()}
