"""Voting schemes (SPEC 6): hand-worked profiles, every tie-break, invariants and errors.

A profile is one query: one similarity vector per voter (t0, t1, ...). Confidence is the
SPEC 5 normalisation max((s - min) / (max - min) - 0.001, 0.001); with similarities 0..10
over a vector whose min is 0 and max 10, a similarity s has confidence s/10 - 0.001 (0 -> .001).
"""

import numpy as np
import pytest
from reference import voting as ref

from vpr_analytics.analytics.voting import THESIS_SCHEMES, VoteConfig, parse_schemes, vote_decisions
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError


def winners(make_lake, profiles, k, schemes=THESIS_SCHEMES):
    got = ref.set_based(make_lake, profiles, k, schemes)
    return {q: {s: got[q, s]["winner_ref_id"] for s in schemes} for q in range(len(profiles))}, got


def test_plurality_and_borda_ties_go_to_summed_confidence(make_lake):
    # R = 4, K = 2. Ballots: t0 [0, 1], t1 [2, 3], t2 [1, 0].
    # confidences (min 0, max 4): t0: .999 .749 .001 .001; t1: .001 .001 .999 .249; t2: .249 .999 .001 .001
    # summed: ref0 1.249, ref1 1.749, ref2 1.001, ref3 .251
    # plurality: first preferences 1, 1, 1, 0 -> three-way tie -> highest summed confidence -> ref 1
    # borda (2 - r): ref0 2 + 1 = 3, ref1 1 + 2 = 3, ref2 2, ref3 1 -> tie 0/1, best rank 0 both
    #   -> summed confidence -> ref 1
    profile = np.array([[4, 3, 0, 0], [0, 0, 4, 1], [1, 4, 0, 0]])
    won, got = winners(make_lake, [profile], 2, ["plurality", "borda"])
    assert won[0] == {"plurality": 1, "borda": 1}
    assert got[0, "plurality"]["score"] == pytest.approx(1.749 / 3, abs=1e-6)


def test_borda_tie_goes_to_best_single_rank_before_confidence(make_lake):
    # refs x=0, y=1, z=2, w=3; K = 3. t0 sims [9.9, 10, 1, 0] -> ballot [y, x, z];
    # t1 sims [9, 1, 0, 10] -> ballot [w, x, y].
    # points (3 - r): y 3 + 1 = 4, x 2 + 2 = 4, w 3, z 1 -> tie x/y
    # best rank: y 0 (on t0), x 1 -> y, although x has the higher summed confidence
    # (x .989 + .899 = 1.888, y .999 + .099 = 1.098) and the lower ref id.
    # plurality: y 1, w 1 -> summed confidence y 1.098 > w .001 + .999 = 1.0 -> y
    profile = np.array([[9.9, 10, 1, 0], [9, 1, 0, 10]])
    won, _ = winners(make_lake, [profile], 3, ["borda", "plurality"])
    assert won[0] == {"borda": 1, "plurality": 1}


def test_borda_tie_of_points_and_rank_goes_to_confidence(make_lake):
    # K = 2. t0 ballot [a, b] (sims a 10, b 9), t1 ballot [b, a] (b 10, a 1): points a 3, b 3,
    # best rank 0 both; summed confidence a .999 + .099 = 1.098 < b .899 + .999 = 1.898 -> b
    profile = np.array([[10, 9, 0], [1, 10, 0]])
    won, _ = winners(make_lake, [profile], 2, ["borda"])
    assert won[0] == {"borda": 1}


def test_symmetric_profile_every_scheme_falls_back_to_lowest_ref_id(make_lake):
    # t0 [2, 1, 0] -> ballot [0, 1]; t1 [1, 2, 0] -> ballot [1, 0]; K = 2.
    # confidences t0: .999 .499 .001, t1: .499 .999 .001 -> summed 1.498 for both 0 and 1 (exactly).
    # plurality 1-1 -> confidence tie -> ref 0. borda 3-3, best rank 0-0, confidence tie -> ref 0.
    # condorcet: M01 = M10 = 1, no winner, 0 wins each -> borda tie -> ref 0.
    # contingent: 1-1, no majority (> 1 needed), runoff 1-1 -> confidence tie -> ref 0.
    # irv: 1-1 of 2 active, no majority; fewest tie -> borda tie -> confidence tie -> eliminate
    #   the highest ref id (1); t1's ballot moves to 0 -> 0 wins 2 of 2.
    profile = np.array([[2, 1, 0], [1, 2, 0]])
    won, got = winners(make_lake, [profile], 2)
    assert won[0] == dict.fromkeys(THESIS_SCHEMES, 0)
    assert got[0, "condorcet"]["has_condorcet_winner"] is False


def test_condorcet_cycle_falls_back_to_borda(make_lake):
    # a=0, b=1, c=2, K = 3; 2 x (a > b > c), 2 x (b > c > a), 1 x (c > a > b).
    # M(a,b) = 2 + 1 = 3 > 2; M(b,c) = 2 + 2 = 4 > 1; M(c,a) = 2 + 1 = 3 > 2: a cycle, one win each.
    # Copeland tie -> Borda (3 - r): a 2*3 + 2*1 + 2 = 10, b 2*2 + 2*3 + 1 = 11, c 2*1 + 2*2 + 3 = 9 -> b
    abc, bca, cab = [3, 2, 1], [1, 3, 2], [2, 1, 3]
    profile = np.array([abc, abc, bca, bca, cab])
    won, got = winners(make_lake, [profile], 3, ["condorcet"])
    assert won[0] == {"condorcet": 1}
    assert got[0, "condorcet"]["has_condorcet_winner"] is False


def test_condorcet_copeland_beats_borda(make_lake):
    # K = R = 4; ballots t0 [0,1,2,3], t1 [3,0,1,2], t2 [2,3,0,1], t3 [2,3,0,1].
    # pairwise (4 voters): 0>1 4-0; 0~2 2-2; 3>0 3-1; 1~2 2-2; 3>1 3-1; 2>3 3-1.
    # wins: 0 {1}, 1 {}, 2 {3}, 3 {0, 1}: no Condorcet winner (3 loses to 2); Copeland -> 3,
    # although Borda (4 - r) ties 0, 2, 3 at 11 and the lowest ref id would give 0.
    profile = np.array([[3, 2, 1, 0], [2, 1, 0, 3], [1, 0, 3, 2], [1, 0, 3, 2]])
    won, got = winners(make_lake, [profile], 4, ["condorcet"])
    assert won[0] == {"condorcet": 3}
    assert got[0, "condorcet"]["has_condorcet_winner"] is False


def test_condorcet_winner_off_some_ballots_and_irv_contingent_paths(make_lake):
    # a..e = 0..4, K = 2: t0, t1 [b, a]; t2 [c, a]; t3 [d, a]; t4 [e, a] (a sim 9, the first 10).
    # a is on every ballot at rank 1: M(a, b) = 3 (t2..t4 rank b nowhere) > 2; a beats c, d, e 4-1.
    #   -> Condorcet winner a, though it has no first preference.
    # plurality: b 2 -> b. borda: a 5 x 1 = 5 > b 2 x 2 = 4 -> a.
    # contingent: b 2 of 5 (no majority); second place c, d, e tie at 1 and in summed confidence
    #   (.999 + 4 x .001 each) -> lowest ref c; runoff: t0, t1 -> b, t2 -> c, t3, t4 rank neither
    #   (exhausted) -> b 2 : 1 -> b.
    # irv: a (0 votes) out first; c, d, e tie at 1 vote, Borda 2 each, confidence tie -> highest
    #   ref e out (t4 exhausted); then d out (t3 exhausted); b holds 2 of 3 -> b.
    profile = np.zeros((5, 5))
    profile[:, 0] = 9
    for voter, first in enumerate([1, 1, 2, 3, 4]):
        profile[voter, first] = 10
    won, got = winners(make_lake, [profile], 2)
    assert won[0] == {"plurality": 1, "borda": 0, "condorcet": 0, "contingent": 1, "irv": 1}
    assert got[0, "condorcet"]["has_condorcet_winner"] is True


def test_contingent_second_place_tie_and_runoff_upset(make_lake):
    # a=0, b=1, c=2, K = 2. t0..t2 [a, c] (a 10, c 5); t3, t4 [b, c] (b 10, c 5); t5, t6 [c, b] (c 10, b 9)
    # first preferences a 3, b 2, c 2 (3 is not > 7/2: no majority)
    # second place b/c tie -> summed confidence b 3 x .001 + 2 x .999 + 2 x .899 = 3.799
    #   < c 3 x .499 + 2 x .499 + 2 x .999 = 4.493 -> c; runoff a vs c: t0..t2 -> a, t3..t6 -> c: c 4-3
    # plurality: a. irv: b/c tie at 2 -> lowest Borda b (2 x 2 + 2 x 1 = 6) < c (3 + 2 + 4 = 9)
    #   -> b out, t3, t4 go to c: c 4 of 7 -> c.
    ac, bc, cb = [10, 0, 5], [0, 10, 5], [0, 9, 10]
    profile = np.array([ac, ac, ac, bc, bc, cb, cb])
    won, _ = winners(make_lake, [profile], 2, ["contingent", "plurality", "irv"])
    assert won[0] == {"contingent": 2, "plurality": 0, "irv": 2}


def test_contingent_majority_wins_outright(make_lake):
    # t0..t2 first choice 0 (3 of 4 > 2) -> 0, whatever the second preferences
    profile = np.array([[10, 9, 0], [10, 0, 9], [10, 0, 9], [0, 10, 9]])
    won, _ = winners(make_lake, [profile], 2, ["contingent"])
    assert won[0] == {"contingent": 0}


def test_irv_fewest_tie_goes_to_lowest_confidence(make_lake):
    # a=0, b=1, c=2, d=3, K = 2: t0 [a, b] (a 10, b 9), t1 [b, a] (b 10, a 2), t2 [c, d] (c 10, d 5).
    # round 1: a 1, b 1, c 1, d 0 of 3: d out (0 votes); round 2: a, b, c at 1 -> lowest Borda
    #   c (2) < a = b (3) -> c out, t2 exhausted; round 3: a 1, b 1 of 2, no majority; Borda tie
    #   -> lowest summed confidence: a .999 + .199 + .001 = 1.199 < b .899 + .999 + .001 = 1.899
    #   -> a out, t0 goes to b: b 2 of 2 -> b (had confidence tied, the highest ref id b would go).
    profile = np.array([[10, 9, 0, 0], [2, 10, 0, 0], [0, 0, 10, 5]])
    won, _ = winners(make_lake, [profile], 2, ["irv", "plurality"])
    # plurality: three-way tie at 1 -> highest summed confidence b 1.899 (c 1.001) -> b
    assert won[0] == {"irv": 1, "plurality": 1}


def test_constant_vector_has_confidence_eps(make_lake):
    # t1 is constant: every confidence 0.001, ballot [0, 1] by lowest ref id.
    # t0 [0, 10, 5] -> ballot [1, 2]; first preferences 1 and 0, tie -> confidence
    # ref 1: .999 + .001 = 1.0 > ref 0: .001 + .001 -> ref 1
    profile = np.array([[0, 10, 5], [3, 3, 3]])
    won, got = winners(make_lake, [profile], 2, ["plurality"])
    assert won[0] == {"plurality": 1}
    assert got[0, "plurality"]["score"] == pytest.approx(1.0 / 2, abs=1e-6)


@pytest.mark.parametrize("k", [1, 3])
def test_unanimous_first_choice_wins_every_scheme(make_lake, k):
    rng = np.random.default_rng(k)
    profiles = []
    for q in range(4):
        sims = rng.random((4, 6))
        sims[:, q] = 2.0  # every voter ranks ref q first
        profiles.append(sims)
    won, _ = winners(make_lake, profiles, k)
    assert won == {q: dict.fromkeys(THESIS_SCHEMES, q) for q in range(4)}


def test_k1_plurality_borda_contingent_irv_agree(make_lake):
    rng = np.random.default_rng(7)
    profiles = [rng.integers(0, 3, (5, 4)) for _ in range(30)]
    won, _ = winners(make_lake, profiles, 1)
    for q, w in won.items():
        assert w["plurality"] == w["borda"] == w["contingent"] == w["irv"], q


def test_weighted_and_adaptive(make_lake):
    # 8 queries, 3 voters; GT ref 0 for every query. t0 always ranks ref 0 first (always right),
    # t1 and t2 always rank ref 1 first (always wrong): plurality 1 (2 votes to 1) is always wrong;
    # weighted plurality: weights = training correct counts t0 6, t1 0, t2 0 (4 folds of 2) -> ref 0.
    prof = np.array([[10, 5, 0], [5, 10, 0], [5, 10, 0]])
    got = ref.set_based(make_lake, [prof] * 8, 2, ["plurality", "weighted_plurality", "weighted_borda", "adaptive"])
    assert all(got[q, "plurality"]["winner_ref_id"] == 1 for q in range(8))
    assert all(got[q, "weighted_plurality"]["winner_ref_id"] == 0 for q in range(8))
    # weighted borda (2 - r): ref 0 6 x 2 + 0 + 0 = 12 vs ref 1 6 x 1 = 6 -> ref 0
    assert all(got[q, "weighted_borda"]["winner_ref_id"] == 0 for q in range(8))
    # adaptive: every thesis scheme; borda (2 - r): ref 0 2 + 1 + 1 = 4, ref 1 1 + 2 + 2 = 5 -> 1;
    # all thesis schemes are always wrong here, so the tie goes to the first, plurality -> ref 1
    assert all(got[q, "adaptive"]["winner_ref_id"] == 1 for q in range(8))


def test_adaptive_picks_best_training_scheme_per_fold(make_lake):
    # 12 random profiles, --folds 3 (contiguous: queries 0-3, 4-7, 8-11). For each held-out fold
    # the adaptive winner must be that of the thesis scheme with the most correct training
    # queries (ties -> the order plurality, borda, condorcet, contingent, irv), re-derived here.
    rng = np.random.default_rng(3)
    profiles = [rng.integers(0, 4, (4, 4)) for _ in range(12)]
    got = ref.set_based(make_lake, profiles, 2, [*THESIS_SCHEMES, "adaptive"], folds=3)
    folds = [q // 4 for q in range(12)]  # contiguous array_split of 12 ids into 3
    for f in range(3):
        train = [q for q in range(12) if folds[q] != f]
        acc = {s: sum(got[q, s]["correct"] for q in train) for s in THESIS_SCHEMES}
        best = max(THESIS_SCHEMES, key=lambda s: (acc[s], -THESIS_SCHEMES.index(s)))
        for q in range(12):
            if folds[q] == f:
                assert got[q, "adaptive"]["winner_ref_id"] == got[q, best]["winner_ref_id"]


def test_parse_schemes():
    assert parse_schemes("all")[:5] == list(THESIS_SCHEMES)
    assert parse_schemes("irv,borda,irv") == ["irv", "borda"]
    with pytest.raises(VprError, match="unknown voting scheme 'copeland'"):
        parse_schemes("copeland")


def test_errors(make_lake):
    lake = make_lake("toy", {"a": np.eye(3), "b": np.eye(3)}, [[0], [1], [2]])
    with Engine(lake.root) as e:
        with pytest.raises(VprError, match="--top-k must be at least 1, got 0"):
            vote_decisions(e, "toy", ["a", "b"], ["plurality"], VoteConfig(top_k=0))
        with pytest.raises(VprError, match="at least two voters"):
            vote_decisions(e, "toy", ["a"], ["plurality"])
        with pytest.raises(VprError, match="at least two voters"):
            vote_decisions(e, "toy", ["a", "a"], ["plurality"])
        with pytest.raises(VprError, match="unknown technique 'zz'"):
            vote_decisions(e, "toy", ["a", "zz"], ["plurality"])
        with pytest.raises(VprError, match="unknown voting scheme"):
            vote_decisions(e, "toy", ["a", "b"], ["dictator"])
