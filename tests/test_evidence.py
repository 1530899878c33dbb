"""SPEC 3 evidence: hand-worked bins, the edge rules, SQL vs the plain-Python reference."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference import switchhit as ref

from vpr_analytics.analytics.evidence import EvidenceConfig, evidence_table, safe_ratio
from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError
from vpr_analytics.lake import Lake


def outcome_frame(data: dict[str, list[ref.Row]], dataset: str = "toy") -> pl.DataFrame:
    """An `outcomes` frame (the lake table's columns) from reference rows."""
    rows = [{"dataset": dataset, "technique": t, "query_id": r.query_id, "top1_ref_id": r.top1_ref_id,
             "top1_score": r.top1_score, "top2_score": r.top2_score, "correct": r.correct,
             "first_correct_rank": None} for t, rs in data.items() for r in rs]
    return pl.DataFrame(rows, schema={"dataset": pl.String, "technique": pl.String, "query_id": pl.Int32,
                                      "top1_ref_id": pl.Int32, "top1_score": pl.Float32, "top2_score": pl.Float32,
                                      "correct": pl.Boolean, "first_correct_rank": pl.Int32})


def outcome_engine(root: Path, data: dict[str, list[ref.Row]], dataset: str = "toy") -> Engine:
    """An engine over a lake whose `outcomes` table holds the given rows (replacing the dataset's)."""
    with Lake(root).transaction() as tx:
        tx.replace("outcomes", dataset=dataset)
        tx.write("outcomes", outcome_frame(data, dataset))
    return Engine(root)


def rows(scores: list[float], correct: list[bool], top2: list[float | None] | None = None) -> list[ref.Row]:
    f32 = [float(np.float32(s)) for s in scores]
    t2 = [None if v is None else float(np.float32(v)) for v in (top2 or [None] * len(scores))]
    return [ref.Row(q, q, s, t2[q], c) for q, (s, c) in enumerate(zip(f32, correct, strict=True))]


TOY = {"a": rows([0.0, 0.125, 0.875, 1.0], [False, False, True, True])}


def test_hand_worked_bayes_two_bins(tmp_path):
    # scores 0, .125, .875, 1 (min 0, max 1 so z = s); B = 2: bins 0, 0, 1, 1.
    # bin 1: X=2, W_b=2, Y_b=0; W = Y = 2; prior P(M) = 2/4 = 0.5.
    # bayes, alpha 1: P(b1|M) = (2+1)/(2+2) = 0.75, P(b1|~M) = (0+1)/(2+2) = 0.25
    # posterior = .5*.75 / (.5*.75 + .5*.25) = .375/.5 = 0.75; Bayes factor 3, log2 = 1.58496
    # bin 0 mirrors it: likelihoods .25/.75, posterior 0.25, Bayes factor 1/3.
    with outcome_engine(tmp_path, TOY) as eng:
        t = evidence_table(eng, "toy", "a", EvidenceConfig(bins=2))
    assert t["n_bin"].to_list() == [2, 2] and t["n_match_bin"].to_list() == [0, 2]
    assert t["prior_match"].to_list() == [0.5, 0.5]
    assert t["likelihood_match"].to_list() == [0.25, 0.75]
    assert t["likelihood_mismatch"].to_list() == [0.75, 0.25]
    assert t["posterior_match"].to_list() == pytest.approx([0.25, 0.75])
    assert t["bayes_factor"].to_list() == pytest.approx([1 / 3, 3.0])
    assert t["log2_bayes_factor"][1] == pytest.approx(math.log2(3))
    assert t["fold"].null_count() == 2  # trained on the whole dataset


def test_hand_worked_thesis_empty_bins_and_infinities(tmp_path):
    # B = 4: z*4 = 0, .5, 3.5, 4 -> bins 0, 0, 3, 3 (1.0 goes to the last bin); bins 1 and 2 empty.
    # thesis: bin 3: W_b/X_b = 2/2 = 1, Y_b/X_b = 0 -> posterior .5*1/(.5*1 + .5*0) = 1, BF = 1/0 = inf
    # bin 0: 0 and 1 -> posterior 0, BF = 0, log2 = -inf; empty bins: no evidence, posterior = prior .5, BF 1
    with outcome_engine(tmp_path, TOY) as eng:
        t = evidence_table(eng, "toy", "a", EvidenceConfig(bins=4, likelihood="thesis"))
    assert t["n_bin"].to_list() == [2, 0, 0, 2]
    assert t["likelihood_match"].to_list() == [0.0, None, None, 1.0]
    assert t["posterior_match"].to_list() == [0.0, 0.5, 0.5, 1.0]
    assert t["bayes_factor"].to_list() == [0.0, 1.0, 1.0, math.inf]
    assert t["log2_bayes_factor"].to_list() == [-math.inf, 0.0, 0.0, math.inf]


def test_constant_scores_and_margin_with_null_top2(tmp_path):
    # every score equal -> max == min -> z = 0 for all: one bin holds everything, posterior = prior
    data = {"a": rows([0.5] * 4, [True, False, True, True])}
    with outcome_engine(tmp_path, data) as eng:
        t = evidence_table(eng, "toy", "a", EvidenceConfig(bins=3))
        # margin with a null top-2 (single reference) is 0 (documented decision): same table
        m = evidence_table(eng, "toy", "a", EvidenceConfig(bins=3, evidence="margin"))
    assert t["n_bin"].to_list() == [4, 0, 0]
    # bayes: bin 0 (3+1)/(3+3) = 2/3 and (1+1)/(1+3) = 1/2 -> .75*(2/3) / (.75*(2/3) + .25*.5) = .5/.625 = .8
    assert t["posterior_match"][0] == pytest.approx(0.8)
    assert m.drop("value_min", "value_max").equals(t.drop("value_min", "value_max"))


def test_safe_ratio_rule():
    f = pl.DataFrame({"n": [2.0, 0.0, 3.0, 0.0, None], "d": [4.0, 0.0, 0.0, 5.0, 1.0]})
    got = f.select(safe_ratio(pl.col("n"), pl.col("d")).alias("r"))["r"].to_list()
    assert got == [0.5, 1.0, math.inf, 0.0, 1.0]


def test_fold_models_exclude_their_fold(tmp_path):
    data = {"a": rows([0.1, 0.2, 0.3, 0.4, 0.5, 0.6], [True, False, True, False, True, True])}
    with outcome_engine(tmp_path, data) as eng:
        t = evidence_table(eng, "toy", "a", EvidenceConfig(bins=2), folds=3)
        one = evidence_table(eng, "toy", "a", EvidenceConfig(bins=2), folds=3, fold=1)
    # folds {0,1} {2,3} {4,5}: model 1 trains on 0,1,4,5 -> min .1, max .6, 3 of 4 correct
    row = one.row(0, named=True)
    assert row["fold"] == 1 and row["prior_match"] == 0.75
    assert row["value_min"] == pytest.approx(0.1) and row["value_max"] == pytest.approx(0.6)
    assert sorted(t["fold"].unique().to_list()) == [0, 1, 2]
    assert t.group_by("fold").agg(pl.col("n_bin").sum())["n_bin"].to_list() == [4, 4, 4]


def test_bad_settings(tmp_path):
    with outcome_engine(tmp_path, TOY) as eng:
        for cfg, msg in [(EvidenceConfig(bins=0), "--bins"), (EvidenceConfig(alpha=-1), "--alpha"),
                         (EvidenceConfig(likelihood="x"), "--likelihood"), (EvidenceConfig(evidence="x"), "--evidence"),
                         (EvidenceConfig(calibration="x"), "--calibration")]:
            with pytest.raises(VprError, match=msg):
                evidence_table(eng, "toy", "a", cfg)
        with pytest.raises(VprError, match="not in the outcomes"):
            evidence_table(eng, "toy", "zzz", EvidenceConfig())
        with pytest.raises(VprError, match="--fold must be"):
            evidence_table(eng, "toy", "a", EvidenceConfig(), folds=2, fold=5)
        with pytest.raises(VprError, match="more than the 4 queries"):
            evidence_table(eng, "toy", "a", EvidenceConfig(), folds=9)


SCORES = st.sampled_from([-0.25, 0.0, 0.1, 0.25, 0.5, 0.75, 0.9, 1.0, 1.5])
DROPS = st.sampled_from([0.0, 0.05, 0.25, 0.5])


@st.composite
def one_technique(draw, n_min: int = 2, n_max: int = 14):
    n = draw(st.integers(n_min, n_max))
    scores = draw(st.lists(SCORES, min_size=n, max_size=n))
    correct = draw(st.lists(st.booleans(), min_size=n, max_size=n))
    if draw(st.booleans()):
        top2 = [s - d for s, d in zip(scores, draw(st.lists(DROPS, min_size=n, max_size=n)), strict=True)]
    else:
        top2 = None
    return rows(scores, correct, top2)


CONFIGS = st.builds(EvidenceConfig, bins=st.integers(1, 6), likelihood=st.sampled_from(["bayes", "thesis"]),
                    alpha=st.sampled_from([0.0, 0.5, 1.0, 2.0]), calibration=st.sampled_from(["minmax", "raw"]),
                    evidence=st.sampled_from(["top1", "margin"]))


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=one_technique(), cfg=CONFIGS, k=st.integers(2, 4))
def test_bins_match_reference(tmp_path, data, cfg, k):
    k = min(k, len(data))
    with outcome_engine(tmp_path, {"a": data}) as eng:
        t = evidence_table(eng, "toy", "a", cfg, folds=k)
    folds = ref.folds_of([r.query_id for r in data], k)
    for f in range(k):
        model = ref.fit(data, {q for q, fq in folds.items() if fq != f}, cfg)
        got = t.filter(pl.col("fold") == f).sort("bin")
        assert list(zip(got["n_bin"], got["n_match_bin"], got["n_mismatch_bin"], strict=True)) == model.counts
        assert got["prior_match"].to_list() == [model.prior] * cfg.bins
        assert got["posterior_match"].to_list() == pytest.approx(model.post, abs=1e-12)
        for lik, lm, lmm, bf in zip(model.lik, got["likelihood_match"], got["likelihood_mismatch"],
                                    got["bayes_factor"], strict=True):
            if lik is None:
                assert lm is None and lmm is None and bf == 1.0
            else:
                assert (lm, lmm) == pytest.approx(lik, abs=1e-12)
                assert bf == pytest.approx(ref.ratio(*lik), rel=1e-12)


def test_cli_evidence(make_lake):
    rng = np.random.default_rng(3)
    lake = make_lake("toy", {"a": rng.random((8, 8)), "b": rng.random((8, 8))}, [[i] for i in range(8)])
    from click.testing import CliRunner

    runner = CliRunner()
    res = runner.invoke(cli, ["--lake", str(lake.root), "evidence", "-d", "toy", "-t", "a", "--bins", "4",
                              "--format", "csv"])
    assert res.exit_code == 0, res.output
    head, *body = res.output.strip().splitlines()
    assert head.split(",")[:4] == ["technique", "fold", "bin", "z_lower"] and len(body) == 4
    res = runner.invoke(cli, ["--lake", str(lake.root), "evidence", "-d", "toy", "-t", "a", "--folds", "2",
                              "--format", "csv"])
    assert res.exit_code == 0 and len(res.output.strip().splitlines()) == 1 + 2 * 10
    res = runner.invoke(cli, ["--lake", str(lake.root), "evidence", "-d", "toy", "-t", "zz"])
    assert res.exit_code != 0
