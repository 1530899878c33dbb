"""The set-based voting SQL against the plain-Python oracle (tests/reference/voting.py) on random
similarity matrices with ties, and against the pref_voting library on tie-free profiles."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference import voting as ref

from vpr_analytics.analytics.folds import assign_folds
from vpr_analytics.analytics.voting import THESIS_SCHEMES

ALL_PLAIN = list(THESIS_SCHEMES)


def check_against_reference(got: dict, profiles: list[np.ndarray], k: int) -> None:
    for q, sims in enumerate(profiles):
        p = ref.Profile(list(sims), k)
        want = ref.winners(p)
        for scheme in THESIS_SCHEMES:
            row = got[q, scheme]
            assert row["winner_ref_id"] == want[scheme], (q, scheme, sims.tolist(), k)
            assert row["score"] == pytest.approx(p.score(want[scheme]), rel=1e-12), (q, scheme)
        assert got[q, "condorcet"]["has_condorcet_winner"] == ref.condorcet(p)[1]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_set_based_equals_reference_with_ties(make_lake, data):
    n_voters = data.draw(st.integers(2, 4), label="voters")
    n_refs = data.draw(st.integers(1, 6), label="refs")
    n_queries = data.draw(st.integers(1, 4), label="queries")
    k = data.draw(st.integers(1, n_refs + 1), label="K")
    values = st.sampled_from([0.0, 0.5, 1.0, 2.0, -1.0])  # few values: many ties
    profiles = [np.array(data.draw(st.lists(st.lists(values, min_size=n_refs, max_size=n_refs),
                                            min_size=n_voters, max_size=n_voters))) for _ in range(n_queries)]
    got = ref.set_based(make_lake, profiles, k, ALL_PLAIN)
    check_against_reference(got, profiles, k)


@pytest.mark.parametrize(("n_voters", "n_refs", "k"), [(3, 8, 3), (8, 12, 4), (5, 6, 10)])
def test_set_based_equals_reference_many_queries(make_lake, n_voters, n_refs, k):
    """Many queries at once (as the real data), ties from rounding, weighted schemes included."""
    rng = np.random.default_rng(n_voters * 100 + n_refs)
    n_queries = 120
    profiles = [np.round(rng.random((n_voters, n_refs)) * 4) / 4 for _ in range(n_queries)]
    gt = [int(rng.integers(0, n_refs)) for _ in range(n_queries)]
    schemes = [*ALL_PLAIN, "weighted_plurality", "weighted_borda"]
    matrices = ref.profiles_to_matrices(profiles)
    lake = make_lake("toy", matrices, [[g] for g in gt])

    from vpr_analytics.analytics.voting import VoteConfig, vote_decisions
    from vpr_analytics.engine import Engine

    with Engine(lake.root) as engine:
        rows = vote_decisions(engine, "toy", list(matrices), schemes, VoteConfig(top_k=k)).to_dicts()
    got = {(r["query_id"], r["scheme"]): r for r in rows}
    check_against_reference(got, profiles, k)
    # weights: a voter's correct top-1 count over the other folds (4 contiguous folds)
    folds = assign_folds(np.arange(n_queries), 4)
    correct = np.array([[ref.ballot(p[v], 1)[0] == gt[q] for v in range(n_voters)] for q, p in enumerate(profiles)])
    for q, sims in enumerate(profiles):
        weights = correct[folds != folds[q]].sum(axis=0).tolist()
        p = ref.Profile(list(sims), k)
        assert got[q, "weighted_plurality"]["winner_ref_id"] == ref.plurality(p, weights), q
        assert got[q, "weighted_borda"]["winner_ref_id"] == ref.borda(p, weights), q
        for scheme in schemes:
            assert got[q, scheme]["correct"] == (got[q, scheme]["winner_ref_id"] == gt[q])


# ---- pref_voting cross-check: complete rankings, no tie at any count ----

def _unique_max(scores: dict) -> bool:
    values = sorted(scores.values(), reverse=True)
    return len(values) == 1 or values[0] != values[1]


def tie_free(p: ref.Profile) -> bool:
    """No tie at any count any of the five schemes makes (so no tie-break is ever used)."""
    fp = p.first_preferences()
    if not _unique_max(fp) or not _unique_max(p.borda()):
        return False
    ordered = sorted(fp.values(), reverse=True)
    if len(ordered) > 2 and ordered[1] == ordered[2]:
        return False
    a, b = sorted(p.candidates, key=lambda c: -fp[c])[:2]
    a_over_b = sum(p.rank(v, a) < p.rank(v, b) for v in range(p.n_voters))
    if 2 * a_over_b == p.n_voters:
        return False
    remaining = set(p.candidates)
    while len(remaining) > 1:
        votes = dict.fromkeys(remaining, 0)
        for bal in p.ballots:
            votes[next(c for c in bal if c in remaining)] += 1
        if max(votes.values()) * 2 > p.n_voters:
            break
        low = min(votes.values())
        if list(votes.values()).count(low) > 1:
            return False
        remaining.remove(next(c for c in remaining if votes[c] == low))
    return True


def random_tie_free_profiles(rng: np.random.Generator, n_voters: int, n_refs: int, n: int) -> list[np.ndarray]:
    out = []
    while len(out) < n:
        sims = np.array([rng.permutation(n_refs) for _ in range(n_voters)], dtype=np.float64)
        if tie_free(ref.Profile(list(sims), n_refs)):
            out.append(sims)
    return out


@pytest.mark.parametrize(("n_voters", "n_refs"), [(3, 3), (5, 4), (4, 5), (7, 4), (6, 6)])
def test_against_pref_voting(make_lake, n_voters, n_refs):
    from pref_voting.iterative_methods import instant_runoff, plurality_with_runoff_put
    from pref_voting.profiles import Profile
    from pref_voting.scoring_methods import borda, plurality

    rng = np.random.default_rng(n_voters * 10 + n_refs)
    profiles = random_tie_free_profiles(rng, n_voters, n_refs, 80)
    got = ref.set_based(make_lake, profiles, n_refs, ALL_PLAIN)  # K = R: complete rankings
    n_condorcet = 0
    for q, sims in enumerate(profiles):
        rankings = [ref.ballot(v, n_refs) for v in sims]
        prof = Profile(rankings)
        assert [got[q, "plurality"]["winner_ref_id"]] == plurality(prof), (q, rankings)
        assert [got[q, "borda"]["winner_ref_id"]] == borda(prof), (q, rankings)
        assert [got[q, "irv"]["winner_ref_id"]] == instant_runoff(prof), (q, rankings)
        assert [got[q, "contingent"]["winner_ref_id"]] == plurality_with_runoff_put(prof), (q, rankings)
        cw = prof.condorcet_winner()
        assert got[q, "condorcet"]["has_condorcet_winner"] == (cw is not None), (q, rankings)
        if cw is not None:
            n_condorcet += 1
            assert got[q, "condorcet"]["winner_ref_id"] == cw, (q, rankings)
    assert n_condorcet > 0
