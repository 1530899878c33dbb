"""SPEC 4 SwitchHit: hand-worked switches, the reference on random data, invariants."""

from __future__ import annotations

import dataclasses

import numpy as np
import polars as pl
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference import switchhit as ref
from test_evidence import DROPS, SCORES, outcome_engine, rows

from vpr_analytics.analytics.evidence import cross_validation_split
from vpr_analytics.analytics.folds import fold_frame
from vpr_analytics.analytics.switchhit import (
    Prepared,
    SwitchHitConfig,
    decide,
    ranking_keys,
    runs_frame,
    switchhit_decisions,
)
from vpr_analytics.analytics.switchhit_report import combination_runs, switchhit_combinations
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError

# Two techniques, four queries, k = 2 contiguous folds {0, 1} and {2, 3}; B = 2, bayes, alpha 1.
HAND = {
    "a": rows([0.25, 0.5, 0.25, 1.0], [False, True, False, True]),
    "b": rows([1.0, 0.25, 0.25, 1.0], [True, False, False, True]),
}


def test_hand_worked_switch(tmp_path):
    # Query 0 (fold 0) is decided by the model trained on queries 2 and 3.
    # a: training scores .25 (wrong), 1.0 (right): min .25, max 1; q2 -> z 0, bin 0; q3 -> z 1, bin 1.
    #    W = Y = 1, prior .5; P(b0|M) = (0+1)/(1+2) = 1/3, P(b1|M) = 2/3, P(b0|~M) = 2/3, P(b1|~M) = 1/3.
    #    posterior bin 0 = .5*(1/3) / (.5*(1/3) + .5*(2/3)) = 1/3; bin 1 = 2/3.
    # b trains on the same outcomes and scores: the same posteriors.
    # q0: a scores .25 -> bin 0 -> posterior 1/3 <= .5: switch. b scores 1.0 -> bin 1: posterior
    #     2/3 > .5: accept b, whose match is right. Path [a, b]; the P(C_ab) ranking needed b's score
    #     (all candidates), techniques_run 2.
    # q1: a .5 -> z = (.5-.25)/.75 = 1/3 -> bin 0 -> 1/3; b .25 -> bin 0 -> 1/3: nobody > .5, the
    #     highest posterior ties at 1/3 -> the earlier one, a (right).
    # Fold 1 models train on q0, q1: a min .25 max .5 (q0 bin 0 wrong, q1 bin 1 right), b min .25
    #     max 1 (q1 bin 0 wrong, q0 bin 1 right): posteriors 1/3 and 2/3 again.
    # q2: a .25 -> 1/3, b .25 -> 1/3: fallback a (wrong). q3: a 1.0 -> z 3 clipped to 1 -> bin 1 ->
    #     2/3 > .5: keep a (right), no switch, techniques_run 1.
    with outcome_engine(tmp_path, HAND) as eng:
        d = switchhit_decisions(eng, "toy", ["a", "b"], SwitchHitConfig(folds=2, bins=2))
    assert d["fold"].to_list() == [0, 0, 1, 1]
    assert d["path"].to_list() == [["a", "b"], ["a", "b"], ["a", "b"], ["a"]]
    assert d["chosen"].to_list() == ["b", "a", "a", "a"]
    assert d["posterior"].to_list() == pytest.approx([2 / 3, 1 / 3, 1 / 3, 2 / 3])
    assert d["correct"].to_list() == [True, True, False, True]  # 3 right; a and b alone get 2 each
    assert d["n_switches"].to_list() == [1, 1, 1, 0]
    assert d["techniques_run"].to_list() == [2, 2, 2, 1]
    assert d.columns == ["query_id", "fold", "path", "n_switches", "chosen", "top1_ref_id", "posterior",
                         "correct", "techniques_run"]


def _prepared(tmp_path, config: SwitchHitConfig) -> Prepared:
    """One query, three techniques with given posteriors and likelihoods (no model fitting)."""
    queries = pl.DataFrame({
        "technique": ["a", "b", "c"], "query_id": [0, 0, 0], "fold": [0, 0, 0],
        "posterior": [0.3, 0.6, 0.9], "top1_ref_id": [5, 6, 7], "correct": [False, True, True],
        "likelihood_match": [0.2, 0.5, 0.4], "likelihood_mismatch": [0.4, 0.5, 0.2],
    }, schema_overrides={"query_id": pl.Int32, "fold": pl.Int32, "top1_ref_id": pl.Int32})
    return ranking_keys(Engine(tmp_path), queries, config)


def test_hand_worked_ranking(tmp_path):
    # a's posterior .3 <= .5: switch. P(C_ab) = (.2*.5)/(.4*.5) = .5, P(C_ac) = (.2*.4)/(.4*.2) = 1:
    # c ranks first although b comes first in the list; c's posterior .9 > .5: accept c.
    cfg = SwitchHitConfig()
    d = decide(_prepared(tmp_path, cfg), runs_frame([["a", "b", "c"]]), cfg)
    assert d["path"].to_list() == [["a", "c"]] and d["chosen"][0] == "c" and d["techniques_run"][0] == 3
    # sequential (thesis Algorithm 1): b is next in the list, .6 > .5: accept b; two techniques run
    seq = dataclasses.replace(cfg, order="sequential")
    d = decide(_prepared(tmp_path, seq), runs_frame([["a", "b", "c"]]), seq)
    assert d["path"].to_list() == [["a", "b"]] and d["techniques_run"][0] == 2
    # theta .95 above every posterior: all tried, highest posterior c answers
    hi = dataclasses.replace(cfg, threshold=0.95)
    d = decide(_prepared(tmp_path, hi), runs_frame([["a", "b", "c"]]), hi)
    assert d["path"].to_list() == [["a", "c", "b"]] and d["chosen"][0] == "c"


@st.composite
def techniques_data(draw, n_tech_min: int = 1, n_tech_max: int = 4):
    n_tech = draw(st.integers(n_tech_min, n_tech_max))
    n = draw(st.integers(4, 12))
    with_top2 = draw(st.booleans())
    data = {}
    for t in range(n_tech):
        scores = draw(st.lists(SCORES, min_size=n, max_size=n))
        correct = draw(st.lists(st.booleans(), min_size=n, max_size=n))
        top2 = ([s - d for s, d in zip(scores, draw(st.lists(DROPS, min_size=n, max_size=n)), strict=True)]
                if with_top2 else None)
        rs = rows(scores, correct, top2)
        refs = draw(st.lists(st.integers(0, 5), min_size=n, max_size=n))
        data[f"t{t}"] = [dataclasses.replace(r, top1_ref_id=x) for r, x in zip(rs, refs, strict=True)]
    return data


CONFIGS = st.builds(
    SwitchHitConfig,
    threshold=st.sampled_from([0.0, 0.25, 0.5, 0.6, 0.75, 1.0]),
    folds=st.integers(2, 4),
    fold_order=st.sampled_from(["contiguous", "interleaved", "random"]),
    seed=st.integers(0, 3),
    bins=st.integers(1, 5),
    likelihood=st.sampled_from(["bayes", "thesis"]),
    alpha=st.sampled_from([0.0, 0.5, 1.0]),
    calibration=st.sampled_from(["minmax", "raw"]),
    evidence=st.sampled_from(["top1", "margin"]),
    ranking=st.sampled_from(["query", "dataset"]),
    reference=st.sampled_from(["primary", "current"]),
    order=st.sampled_from(["complementarity", "sequential"]),
)


def check_against_reference(got: pl.DataFrame, want: list[dict]) -> None:
    assert got["query_id"].to_list() == [w["query_id"] for w in want]
    for col in ("fold", "path", "n_switches", "chosen", "top1_ref_id", "correct", "techniques_run"):
        assert got[col].to_list() == [w[col] for w in want], col
    assert got["posterior"].to_list() == pytest.approx([w["posterior"] for w in want], abs=1e-12)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=techniques_data(), cfg=CONFIGS)
def test_matches_reference(tmp_path, data, cfg):
    cfg = dataclasses.replace(cfg, folds=min(cfg.folds, len(data["t0"])))  # settings are frozen
    techs = list(data)
    with outcome_engine(tmp_path, data) as eng:
        got = switchhit_decisions(eng, "toy", techs, cfg)
    check_against_reference(got, ref.switchhit(data, techs, cfg))


@pytest.mark.parametrize("variant", [
    {}, {"likelihood": "thesis"}, {"calibration": "raw"}, {"evidence": "margin"}, {"ranking": "dataset"},
    {"reference": "current"}, {"order": "sequential"}, {"fold_order": "interleaved"},
    {"fold_order": "random", "seed": 7}, {"ranking": "dataset", "reference": "current"},
])
@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=techniques_data(3, 4), theta=st.sampled_from([0.3, 0.5, 0.7]))
def test_each_variant_matches_reference(tmp_path, variant, data, theta):
    cfg = SwitchHitConfig(threshold=theta, folds=3, bins=4, **variant)
    techs = list(data)
    with outcome_engine(tmp_path, data) as eng:
        got = switchhit_decisions(eng, "toy", techs, cfg)
    check_against_reference(got, ref.switchhit(data, techs, cfg))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=techniques_data(2, 4), cfg=CONFIGS)
def test_invariants(tmp_path, data, cfg):
    cfg = dataclasses.replace(cfg, folds=min(cfg.folds, len(data["t0"])))  # settings are frozen
    techs = list(data)
    with outcome_engine(tmp_path, data) as eng:
        zero = switchhit_decisions(eng, "toy", techs, dataclasses.replace(cfg, threshold=0.0))
        one = switchhit_decisions(eng, "toy", techs, dataclasses.replace(cfg, threshold=1.0))
        alone = switchhit_decisions(eng, "toy", techs[:1], cfg)
        from vpr_analytics.analytics.switchhit import prepare
        post = prepare(eng, "toy", techs, cfg).queries
    primary = {r.query_id: r for r in data[techs[0]]}
    # every path starts with the primary
    assert all(p[0] == techs[0] for p in zero["path"].to_list() + one["path"].to_list())
    # theta = 0: no switch unless the primary's posterior is exactly 0
    p0 = post.filter(pl.col("technique") == techs[0]).sort("query_id")["posterior"].to_list()
    for row, p in zip(zero.iter_rows(named=True), p0, strict=True):
        if p > 0:
            assert row["path"] == [techs[0]] and row["correct"] == primary[row["query_id"]].correct
        else:
            assert row["n_switches"] >= 1
    # a single technique equals that technique
    assert alone["chosen"].to_list() == [techs[0]] * alone.height
    assert alone["correct"].to_list() == [primary[q].correct for q in alone["query_id"].to_list()]
    assert alone["top1_ref_id"].to_list() == [primary[q].top1_ref_id for q in alone["query_id"].to_list()]
    # theta above every posterior: every member tried, the highest posterior (ties: input order) answers
    pos = {t: i for i, t in enumerate(techs)}
    best = (post.with_columns(pl.col("technique").replace_strict(pos).alias("pos"))
            .sort(["query_id", "posterior", "pos"], descending=[False, True, False])
            .group_by("query_id", maintain_order=True).first())
    above = best.filter(pl.col("posterior") < 1.0)["query_id"].to_list()
    got = one.filter(pl.col("query_id").is_in(above))
    assert got["chosen"].to_list() == best.filter(pl.col("query_id").is_in(above))["technique"].to_list()
    assert all(len(p) == len(techs) for p in got["path"].to_list())


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 30), k=st.integers(2, 6), order=st.sampled_from(["contiguous", "interleaved", "random"]),
       seed=st.integers(0, 9))
def test_folds_partition_and_models_never_see_their_queries(n, k, order, seed):
    k = min(k, n)
    folds = fold_frame(np.arange(n), k, order, seed)
    training, test = cross_validation_split(folds)
    assert sorted(test["query_id"].to_list()) == list(range(n))  # each query decided exactly once
    assert test.join(training, on=["model", "query_id"]).height == 0  # never by a model that saw it
    # each model trains on every query outside its fold
    assert training.height == (k - 1) * n


def test_posterior_does_not_depend_on_own_outcome(tmp_path):
    # no leakage: flipping query 1's outcome changes other folds' models, never its own posterior
    base = {"a": rows([0.1, 0.4, 0.9, 0.3, 0.8, 0.6], [True, False, True, False, True, True]),
            "b": rows([0.5, 0.2, 0.7, 0.9, 0.1, 0.6], [False, True, True, False, False, True])}
    flipped = {"a": [dataclasses.replace(r, correct=not r.correct) if r.query_id == 1 else r for r in base["a"]],
               "b": base["b"]}
    cfg = SwitchHitConfig(folds=3, bins=3, threshold=1.0)
    from vpr_analytics.analytics.switchhit import prepare
    with outcome_engine(tmp_path, base) as eng:
        p1 = prepare(eng, "toy", ["a", "b"], cfg).queries
    with outcome_engine(tmp_path, flipped) as eng:
        p2 = prepare(eng, "toy", ["a", "b"], cfg).queries
    own = (pl.col("query_id") == 1)
    assert p1.filter(own).sort("technique")["posterior"].to_list() == p2.filter(own).sort("technique")["posterior"].to_list()
    assert p1.filter(~own)["posterior"].to_list() != p2.filter(~own)["posterior"].to_list()


def test_all_combinations_equal_single_runs(tmp_path):
    rng = np.random.default_rng(5)
    data = {f"t{i}": rows(rng.choice([0.1, 0.3, 0.5, 0.7, 0.9], 12).tolist(), rng.random(12) < 0.5)
            for i in range(4)}
    cfg = SwitchHitConfig(folds=3)
    with outcome_engine(tmp_path, data) as eng:
        ranking, decisions = switchhit_combinations(eng, "toy", list(data), 3, cfg)
        assert ranking.height == 4 * 3 and decisions.height == 12 * 12
        for combo in combination_runs(list(data), 3):
            single = switchhit_decisions(eng, "toy", combo, cfg)
            got = decisions.filter(pl.col("combination") == "+".join(combo)).drop("combination")
            assert got.equals(single)
            row = ranking.filter(pl.col("techniques") == ",".join(combo)).row(0, named=True)
            best = max(combo, key=lambda t: (sum(r.correct for r in data[t]), -combo.index(t)))
            assert row["best_member"] == best
            assert row["gain_queries"] == single["correct"].sum() - sum(r.correct for r in data[best])
    assert ranking["gain_queries"].to_list() == sorted(ranking["gain_queries"].to_list(), reverse=True)


def test_bad_input(tmp_path):
    with outcome_engine(tmp_path, HAND) as eng:
        for cfg, msg in [(SwitchHitConfig(threshold=1.5), "--threshold"), (SwitchHitConfig(threshold=-0.1), "--threshold"),
                         (SwitchHitConfig(bins=0), "--bins"), (SwitchHitConfig(folds=5), "more than the 4 queries"),
                         (SwitchHitConfig(ranking="x"), "--ranking"), (SwitchHitConfig(reference="x"), "--reference"),
                         (SwitchHitConfig(order="x"), "order"), (SwitchHitConfig(fold_order="x"), "--fold-order")]:
            with pytest.raises(VprError, match=msg):
                switchhit_decisions(eng, "toy", ["a", "b"], cfg)
        with pytest.raises(VprError, match="not in the outcomes"):
            switchhit_decisions(eng, "toy", ["a", "zz"], SwitchHitConfig(folds=2))
        with pytest.raises(VprError, match="more than once"):
            switchhit_decisions(eng, "toy", ["a", "a"], SwitchHitConfig(folds=2))
        with pytest.raises(VprError, match="at least 1"):
            switchhit_decisions(eng, "toy", [], SwitchHitConfig(folds=2))
