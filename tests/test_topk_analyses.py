"""Analyses over top-K storage (issue 9): equal to full storage when K >= R; exact or flagged when K < R."""

from __future__ import annotations

import warnings

import numpy as np
import polars as pl
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from reference import fusion as fref
from reference import topk as ref
from reference.metrics import average_precision
from test_topk import topk_lake

from vpr_analytics.analytics import fusion
from vpr_analytics.analytics.complementarity import pair_table
from vpr_analytics.analytics.metrics import TopKBoundWarning, mean_average_precision, technique_metrics
from vpr_analytics.analytics.switchfuse import switchfuse
from vpr_analytics.analytics.switchhit import SwitchHitConfig, switchhit_decisions
from vpr_analytics.analytics.units import Unit
from vpr_analytics.analytics.voting import (
    ALL_SCHEMES,
    THESIS_SCHEMES,
    VoteConfig,
    build_profile,
    vote_decisions,
)
from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError

HYP = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
Q, R = 24, 10
TECHS = ("a", "b", "c", "d")
UNITS = [Unit("first", ("a", "b", "c")), Unit("second", ("d", "c"))]


def every_result(root) -> dict[str, pl.DataFrame]:
    """Every analysis that reads the lake, on dataset d, as frames to compare."""
    with Engine(root) as eng, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = {
            "outcomes": eng.query("SELECT * EXCLUDE (dataset) FROM outcomes ORDER BY technique, query_id"),
            "metrics": technique_metrics(eng, "d"),
            "map": mean_average_precision(eng, "d"),
            "complementarity": pair_table(eng, "d"),
            "fusion": fusion.fuse_fixed(eng, "d", list(TECHS)),
            "switchhit": switchhit_decisions(eng, "d", ["a", "b", "c"], SwitchHitConfig()),
            "voting": vote_decisions(eng, "d", list(TECHS), list(ALL_SCHEMES), VoteConfig(top_k=3)),
        }
        sf = switchfuse(eng, "d", UNITS, SwitchHitConfig())
        out["switchfuse_summary"] = sf.summary
        out["switchfuse_decisions"] = sf.decisions
        out["switchfuse_outcomes"] = sf.system_outcomes.sort("system", "query_id")
    return out


# mAP is an avg() over per-query doubles: DuckDB's parallel aggregation adds them in a varying
# order, so it differs in the last ulp between two runs of the same lake (full storage too)
SUMMED = {"map", "map_upper"}


def assert_same(got: pl.DataFrame, want: pl.DataFrame, what: str) -> None:
    """Equal frames: the same columns and values, exactly, except the last ulp of SUMMED columns."""
    assert got.schema == want.schema, what
    for col in want.columns:
        if col in SUMMED:
            assert np.allclose(got[col].to_numpy(), want[col].to_numpy(), rtol=0, atol=1e-14, equal_nan=True), (what, col)
        else:
            assert got[col].equals(want[col]), (what, col)


@pytest.fixture(scope="module")
def tied_matrices():
    """Integer-valued matrices (many ties), one constant row, GT of one or two refs (some empty)."""
    rng = np.random.default_rng(11)
    mats = {t: rng.integers(0, 5, (Q, R)).astype(float) for t in TECHS}
    mats["b"][3] = 2.0  # a constant vector normalises to eps everywhere
    gt = [[] if q % 7 == 6 else sorted({q % R, (3 * q + 1) % R}) for q in range(Q)]
    return mats, gt


@pytest.fixture(scope="module")
def full_results(tmp_path_factory, tied_matrices):
    mats, gt = tied_matrices
    return every_result(topk_lake(tmp_path_factory.mktemp("full") / "lake", "d", mats, gt, None).root)


@pytest.mark.parametrize("k", [R, R + 3])
def test_k_at_least_r_equals_full_storage(tmp_path, tied_matrices, full_results, k):
    mats, gt = tied_matrices
    got = every_result(topk_lake(tmp_path / "lake", "d", mats, gt, k).root)
    assert got.keys() == full_results.keys()
    for name, frame in full_results.items():
        assert_same(got[name], frame, name)
    assert got["fusion"]["match_exact"].all() and got["fusion"]["score_exact"].all()
    assert (got["map"]["n_queries_bounded"] == 0).all()
    assert np.allclose(got["map"]["map"].to_numpy(), got["map"]["map_upper"].to_numpy(), rtol=0, atol=1e-14)


def test_k_below_r_keeps_outcome_based_results_exact(tmp_path, tied_matrices, full_results):
    """Outcomes are computed from the full matrix at ingest: everything built on them is exact."""
    mats, gt = tied_matrices
    got = every_result(topk_lake(tmp_path / "lake", "d", mats, gt, 3).root)
    for name in ("outcomes", "complementarity", "switchhit"):
        assert_same(got[name], full_results[name], name)
    exact_cols = [c for c in full_results["metrics"].columns if c != "map"]
    assert_same(got["metrics"].select(exact_cols), full_results["metrics"].select(exact_cols), "metrics")
    # mAP: the stored lists' value is a lower bound, map_upper an upper bound
    low, high, true = got["map"]["map"], got["map"]["map_upper"], full_results["map"]["map"]
    assert ((low <= true + 1e-12) & (true <= high + 1e-12)).all()
    assert (got["map"]["n_queries_bounded"] > 0).any()


# --- mAP over top-K -------------------------------------------------------------------------------

def test_hand_worked_map_bounds(tmp_path):
    # one query, R = 5, GT {1, 4}; similarities rank refs 0, 1, 2, 3, 4 (full AP = (1/2 + 2/5) / 2 = 0.45)
    m = np.array([[0.9, 0.8, 0.7, 0.6, 0.5]])
    lake = topk_lake(tmp_path / "l", "d", {"a": m}, [[1, 4]], 2)
    with Engine(lake.root) as eng:
        row = mean_average_precision(eng, "d").row(0, named=True)
    # stored top 2: refs 0, 1 -> GT ref 1 at rank 2 (precision 1/2), ref 4 left out: AP >= (1/2) / 2 = 0.25;
    # at best ref 4 comes at rank 3 with precision 2/3: AP <= (1/2 + 2/3) / 2 = 0.58333
    assert row["map"] == pytest.approx(0.25)
    assert row["map_upper"] == pytest.approx((0.5 + 2 / 3) / 2)
    assert row["n_queries_bounded"] == 1 and row["n_queries_with_gt"] == 1


def test_map_of_query_without_stored_gt_counts_zero(tmp_path):
    # q0: GT {2} outside the top 1 -> AP 0 in [0, 1/2]; q1: GT {0} = top 1 -> AP 1, exact
    m = np.array([[1.0, 0.5, 0.0], [1.0, 0.5, 0.0]])
    lake = topk_lake(tmp_path / "l", "d", {"a": m}, [[2], [0]], 1)
    with Engine(lake.root) as eng:
        row = mean_average_precision(eng, "d").row(0, named=True)
    assert (row["map"], row["map_upper"], row["n_queries_bounded"]) == (pytest.approx(0.5), pytest.approx(0.75), 1)


@st.composite
def map_case(draw):
    q, r = draw(st.integers(1, 4)), draw(st.integers(2, 8))
    m = draw(arrays(np.float32, (q, r), elements=st.integers(0, 3).map(float)))
    gt = [sorted(draw(st.sets(st.integers(0, r - 1), max_size=3))) for _ in range(q)]
    return m, gt, draw(st.integers(1, r))


@HYP
@given(map_case())
def test_map_bounds_match_reference(tmp_path_factory, case):
    m, gt, k = case
    lake = topk_lake(tmp_path_factory.mktemp("map") / "lake", "d", {"a": m}, gt, k)
    with Engine(lake.root) as eng:
        got = mean_average_precision(eng, "d")
    with_gt = [q for q in range(m.shape[0]) if gt[q]]
    if not with_gt:
        assert got.height == 0
        return
    lows, bounded = [], 0
    for q in with_gt:
        kept = ref.ranking(m[q])[:k]
        found = [rank for rank, r in enumerate(kept, start=1) if r in gt[q]]
        lows.append(sum((i + 1) / rank for i, rank in enumerate(found)) / len(gt[q]))
        bounded += len(found) < len(gt[q])
    full = np.mean([average_precision(m[q], gt[q]) for q in with_gt])
    row = got.row(0, named=True)
    assert row["map"] == pytest.approx(np.mean(lows), abs=1e-12)
    assert row["n_queries_bounded"] == bounded
    assert row["map"] - 1e-12 <= full <= row["map_upper"] + 1e-12


# --- fusion over top-K ----------------------------------------------------------------------------

def _fused(lake, techniques=("a", "b")) -> list[dict]:
    with Engine(lake.root) as eng:
        return fusion.fuse_fixed(eng, "d", list(techniques)).rows(named=True)


def test_fused_winner_outside_a_top_k_is_flagged(tmp_path):
    # a: [1, .9, 0, 0] -> D^ [.999, .899, .001, .001];  b: [0, 1, .95, .9] -> [.001, .999, .949, .899]
    # full sums [1.0, 1.898, .95, .9]: ref 1. With K = 1, a keeps ref 0, b keeps ref 1; the missing
    # values count eps: ref 0 = .999 + .001 = 1.0, ref 1 = .001 + .999 = 1.0 -> tie -> ref 0 (a bound:
    # ref 1's upper bound .999 + a's K-th D^ .999 = 1.998 > 1.0)
    a = np.array([[1.0, 0.9, 0.0, 0.0]])
    b = np.array([[0.0, 1.0, 0.95, 0.9]])
    full = _fused(topk_lake(tmp_path / "f", "d", {"a": a, "b": b}, [[1]], None))[0]
    top = _fused(topk_lake(tmp_path / "t", "d", {"a": a, "b": b}, [[1]], 1))[0]
    assert (full["fused_ref_id"], full["correct"], full["match_exact"]) == (1, True, True)
    assert (top["fused_ref_id"], top["correct"], top["match_exact"], top["score_exact"]) == (0, False, False, False)
    assert top["fused_score"] == pytest.approx(0.5, abs=1e-11) and top["fused_score"] < full["fused_score"]


def test_fused_winner_provably_exact(tmp_path):
    # K = 2. a: [1, 0, 0, 0] keeps refs 0, 1 (tie at 0 -> lowest id), K-th D^ .001;
    #        b: [1, .5, 0, 0] keeps refs 0, 1, K-th D^ .499.
    # ref 0 = .999 + .999 = 1.998 (both stored: score exact); ref 1 = .001 + .499 = .5 (stored in both);
    # refs 2, 3 (stored nowhere) are at most .001 + .499 = .5 < 1.998 -> the match is provably exact
    a = np.array([[1.0, 0.0, 0.0, 0.0]])
    b = np.array([[1.0, 0.5, 0.0, 0.0]])
    top = _fused(topk_lake(tmp_path / "t", "d", {"a": a, "b": b}, [[0]], 2))[0]
    assert (top["fused_ref_id"], top["match_exact"], top["score_exact"]) == (0, True, True)
    assert top["fused_score"] == pytest.approx(0.999, abs=1e-11)


def test_exact_match_with_a_bounded_score(tmp_path):
    # K = 2. a = c = [1, 0, 0, 0, 0] keep refs 0, 1 (K-th D^ .001); b = [0, 1, .1, 0, 0] keeps refs 1, 2
    # (K-th D^ .099). ref 0 misses b: lower bound .999 + .999 + .001 = 1.999; every other ref is at most
    # 1.001 (ref 1, stored everywhere) -> the match is exact, its score only a lower bound
    a = np.array([[1.0, 0, 0, 0, 0]])
    b = np.array([[0.0, 1, 0.1, 0, 0]])
    top = _fused(topk_lake(tmp_path / "t", "d", {"a": a, "b": b, "c": a.copy()}, [[0]], 2), ("a", "b", "c"))[0]
    assert (top["fused_ref_id"], top["match_exact"], top["score_exact"]) == (0, True, False)
    assert top["fused_score"] == pytest.approx(1.999 / 3, abs=1e-11)


@st.composite
def fusion_case(draw):
    q, r, n_t = draw(st.integers(1, 4)), draw(st.integers(2, 8)), draw(st.integers(1, 3))
    grid = draw(st.booleans())
    elements = st.integers(0, 3).map(float) if grid else st.integers(0, 1000).map(lambda v: v / 1000)
    mats = {f"t{i}": draw(arrays(np.float32, (q, r), elements=elements)) for i in range(n_t)}
    return mats, draw(st.integers(1, r)), [[draw(st.integers(0, r - 1))] for _ in range(q)]


@HYP
@given(fusion_case())
def test_fusion_bounds_and_flags_match_reference(tmp_path_factory, case):
    mats, k, gt = case
    lake = topk_lake(tmp_path_factory.mktemp("fu") / "lake", "d", mats, gt, k)
    got = _fused(lake, tuple(mats))
    for row in got:
        q = row["query_id"]
        vectors = [mats[t][q] for t in sorted(mats)]
        want = ref.bounded_fusion(vectors, k)
        assert (row["fused_ref_id"], row["match_exact"], row["score_exact"]) == (
            want["ref"], want["match_exact"], want["score_exact"])
        assert row["fused_score"] == pytest.approx(want["score"], abs=1e-11)
        # the flags are a proof: exact means equal to the full-matrix fusion
        full_ref, full_score = fref.fuse_vectors(vectors)
        if row["match_exact"]:
            assert row["fused_ref_id"] == full_ref
        if row["match_exact"] and row["score_exact"]:  # the chosen ref's score is exact, and it is the winner
            assert row["fused_score"] == pytest.approx(full_score, abs=1e-11)
        assert row["fused_score"] <= full_score + 1e-11  # a lower bound in any case
        if k >= vectors[0].size:
            assert row["match_exact"] and row["score_exact"] and row["fused_ref_id"] == full_ref


def test_exactness_note_counts():
    # 4 queries: 2 exact (1 correct), 2 not exact -> full-matrix accuracy in [1/4, 3/4]
    frame = pl.DataFrame({"match_exact": [True, True, False, False], "score_exact": [True, True, True, False],
                          "correct": [True, False, False, True]})
    assert fusion.exactness_note(frame, "fuse") == (
        "fuse: top-K storage: the fused match of 2 of 4 queries is not provably the full-matrix one "
        "(refs outside a technique's top-K count as eps), so the full-matrix accuracy lies in "
        "[0.2500, 0.7500]; fused_score is a lower bound for 1")
    assert fusion.exactness_note(frame.filter(pl.col("score_exact") & pl.col("match_exact"))) is None


# --- CLI notes ------------------------------------------------------------------------------------

def test_cli_notes_bounds_only_in_top_k_mode(tmp_path, tied_matrices):
    mats, gt = tied_matrices
    runner = CliRunner()
    for k, expect in ((None, False), (R, False), (2, True)):
        lake = topk_lake(tmp_path / f"lake{k}", "d", mats, gt, k)
        fuse = runner.invoke(cli, ["--lake", str(lake.root), "fuse", "-d", "d", "--format", "csv"])
        assert fuse.exit_code == 0, fuse.output
        assert fuse.stdout.splitlines()[0] == "system,techniques,n_correct,accuracy,auc_pr,ep"
        assert ("fuse: top-K storage: the fused match of" in fuse.stderr) == expect
        met = runner.invoke(cli, ["--lake", str(lake.root), "metrics", "-d", "d", "--format", "csv", "--no-save"])
        assert met.exit_code == 0, met.output
        assert ("map is the stored lists' mAP, a lower bound" in met.stderr) == expect


def test_metrics_warns_for_bounded_map(tmp_path, tied_matrices):
    mats, gt = tied_matrices
    lake = topk_lake(tmp_path / "lake", "d", mats, gt, 2)
    with Engine(lake.root) as eng, pytest.warns(TopKBoundWarning, match=r"a \(map 0\.\d+ <= mAP <= 0\.\d+"):
        technique_metrics(eng, "d")


# --- voting over top-K ----------------------------------------------------------------------------

def _profile(root, top_k: int):
    with Engine(root) as eng, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with build_profile(eng, "d", list(TECHS), top_k) as profile:
            ballots, candidates = profile.ballots, profile.candidates
        decisions = vote_decisions(eng, "d", list(TECHS), list(THESIS_SCHEMES), VoteConfig(top_k=top_k))
    return ballots, candidates, decisions


@pytest.mark.parametrize("storage", [4, 8])
def test_voting_ballots_exact_confidence_bounded(tmp_path, tied_matrices, storage):
    """Ballot depth 3 <= storage < R: ballots, ranks and counts are exact; summed confidence of a
    candidate some voter did not store is a lower bound (that voter counts 0.001), flagged."""
    mats, gt = tied_matrices
    full_b, full_c, full_d = _profile(topk_lake(tmp_path / "full", "d", mats, gt, None).root, 3)
    top_b, top_c, top_d = _profile(topk_lake(tmp_path / "top", "d", mats, gt, storage).root, 3)
    key = ["voter", "query_id", "ref_id"]
    ranked = ["voter", "query_id", "ref_id", "rank"]
    assert_same(top_b.filter(pl.col("rank").is_not_null()).select(ranked).sort(key),
                full_b.filter(pl.col("rank").is_not_null()).select(ranked).sort(key), "ballots")
    # every stored confidence equals the full one (min/max come from score_stats)
    both = top_b.join(full_b, on=key, suffix="_full")
    assert both.height == top_b.height and (both["confidence"] == both["confidence_full"]).all()
    c = top_c.join(full_c, on=["query_id", "ref_id"], suffix="_full").sort("query_id", "ref_id")
    assert c.height == full_c.height == top_c.height
    for col in ("n_on_ballot", "first_preferences", "borda_points", "best_rank", "n_voters"):
        assert c[col].equals(c[f"{col}_full"].alias(col)), col
    assert c["confidence_exact_full"].all() and not c["confidence_exact"].all()
    exact = c.filter(pl.col("confidence_exact"))
    assert (exact["summed_confidence"] == exact["summed_confidence_full"]).all()
    assert (c["summed_confidence"] <= c["summed_confidence_full"]).all()  # a missing value may be the eps floor
    # a decision can differ from the full one only on a query with a bounded summed confidence
    flagged = c.group_by("query_id").agg((~pl.col("confidence_exact").all()).alias("bounded"))
    d = (top_d.join(full_d, on=["scheme", "query_id"], suffix="_full").join(flagged, on="query_id")
         .with_columns(((pl.col("winner_ref_id") != pl.col("winner_ref_id_full"))
                        | (pl.col("score") != pl.col("score_full"))).alias("differs")))
    assert d.filter(pl.col("differs") & ~pl.col("bounded")).height == 0
    if storage == 4:
        assert d.filter(pl.col("differs")).height > 0  # the bounds do matter here


def test_hand_worked_vote_with_bounded_confidence(tmp_path):
    # storage K = 2, ballots of depth 1. q0: a = [1, .5, 0, 0] keeps refs 0, 1; b = [.9, 1, 0, .2] keeps 1, 0.
    #   ballots a: 0, b: 1 -> plurality tie 1-1 -> summed confidence, every value stored:
    #   ref 0 = .999 + .899 = 1.898, ref 1 = .499 + .999 = 1.498 -> ref 0, exact.
    # q1: a = [1, .8, .9, 0] keeps refs 0, 2 (ref 1 left out); b = [.5, 1, 0, 0] keeps 1, 0.
    #   full: ref 0 = .999 + .499 = 1.498, ref 1 = .799 + .999 = 1.798 -> ref 1;
    #   top-K: a's value for ref 1 counts .001: ref 1 = 1.0 < 1.498 -> ref 0 (flagged a bound)
    a = np.array([[1, 0.5, 0, 0], [1, 0.8, 0.9, 0]])
    b = np.array([[0.9, 1, 0, 0.2], [0.5, 1, 0, 0]])
    winners = {}
    for k in (None, 2):
        lake = topk_lake(tmp_path / f"l{k}", "d", {"a": a, "b": b}, [[0], [1]], k)
        with Engine(lake.root) as eng, warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with build_profile(eng, "d", ["a", "b"], 1) as profile:
                cand = profile.candidates
            dec = vote_decisions(eng, "d", ["a", "b"], ["plurality"], VoteConfig(top_k=1))
        winners[k] = dec["winner_ref_id"].to_list()
        exact = cand.group_by("query_id").agg(pl.col("confidence_exact").all()).sort("query_id")
        assert exact["confidence_exact"].to_list() == ([True, True] if k is None else [True, False])
        assert any("lower bound for 1 of 2 queries" in str(w.message) for w in caught) == (k == 2)
    assert winners == {None: [0, 1], 2: [0, 0]}


def test_ballot_deeper_than_storage_is_refused(tmp_path, tied_matrices):
    mats, gt = tied_matrices
    lake = topk_lake(tmp_path / "top", "d", mats, gt, 4)
    with Engine(lake.root) as eng, pytest.raises(VprError, match="ballot depth --top-k 5 is deeper than the 4"):
        vote_decisions(eng, "d", list(TECHS), ["plurality"], VoteConfig(top_k=5))
    with Engine(lake.root) as eng, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert vote_decisions(eng, "d", list(TECHS), ["plurality"], VoteConfig(top_k=4)).height == Q


def test_cli_vote_notes_bounded_confidence(tmp_path, tied_matrices):
    mats, gt = tied_matrices
    runner = CliRunner()
    for k, expect in ((None, False), (3, True)):
        lake = topk_lake(tmp_path / f"lake{k}", "d", mats, gt, k)
        res = runner.invoke(cli, ["--lake", str(lake.root), "vote", "-d", "d", "--scheme", "plurality,borda",
                                  "--top-k", "3", "--format", "csv"])
        assert res.exit_code == 0, res.output
        assert res.stdout.splitlines()[0].startswith("scheme,n_correct,accuracy,auc_pr,ep")
        assert ("summed confidence (score, and ties broken by it) is a lower bound for" in res.stderr) == expect
