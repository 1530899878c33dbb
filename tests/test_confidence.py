"""Confidence estimators, isotonic calibration, `vpr confidence` and `vpr select` (docs/methods.md §12)."""

from __future__ import annotations

import csv
import io

import numpy as np
import polars as pl
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from sklearn.isotonic import IsotonicRegression
from sklearn.metrics import roc_auc_score

from vpr_analytics.analytics.calibration import isotonic_calibrated, isotonic_fit, isotonic_predict
from vpr_analytics.analytics.confidence import confidence_table
from vpr_analytics.analytics.selection import choose, decide, probabilities, summary
from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.ingest.core import TechniqueMatrix, ingest
from vpr_analytics.ingest.ground_truth import GroundTruth
from vpr_analytics.lake import Lake
from vpr_analytics.settings import ConfidenceSettings, SelectSettings

# --- isotonic calibration: scikit-learn parity --------------------------------------------------

@settings(max_examples=200, deadline=None)
@given(st.data())
def test_isotonic_equals_sklearn(data):
    n = data.draw(st.integers(1, 80))
    decimals = data.draw(st.integers(0, 3))  # few decimals: many ties in x
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    x = np.round(rng.normal(size=n), decimals)
    y = (rng.random(n) < data.draw(st.floats(0, 1))).astype(float)
    test = np.concatenate([rng.normal(size=30) * 3, x, [x.min() - 1, x.max() + 1]])
    want = IsotonicRegression(y_min=0, y_max=1, increasing=True, out_of_bounds="clip").fit(x, y).predict(test)
    got = isotonic_predict(isotonic_fit(x, y), test)
    assert np.abs(got - want).max() <= 1e-9


def test_isotonic_hand_worked():
    # x = 1, 2, 3, 4 with y = 1, 0, 1, 1: 1 > 0 violates, pooled to 0.5, 0.5; then 1, 1.
    # Knots (1, .5) (2, .5) (3, 1) (4, 1); at 2.5 the interpolation gives 0.75; outside clipped.
    iso = isotonic_fit(np.array([1.0, 2, 3, 4]), np.array([1.0, 0, 1, 1]))
    assert iso.y.tolist() == [0.5, 0.5, 1.0, 1.0]
    assert isotonic_predict(iso, np.array([0.0, 2.5, 9.0])).tolist() == [0.5, 0.75, 1.0]
    # one distinct x: the mean of its y everywhere
    assert isotonic_predict(isotonic_fit(np.array([3.0, 3.0]), np.array([0.0, 1.0])), np.array([-5.0, 7])).tolist() \
        == [0.5, 0.5]


def test_isotonic_calibrated_uses_only_training_queries():
    # two models: model 0 trained on queries 0..3 decides 4..5; the values of 4..5 do not move it
    values = pl.DataFrame({"technique": ["t"] * 6, "query_id": list(range(6)), "top1_ref_id": [0] * 6,
                           "correct": [False, False, True, True, False, True],
                           "value": [0.0, 1.0, 2.0, 3.0, 2.5, 0.5]})
    training = pl.DataFrame({"model": [0] * 4, "query_id": [0, 1, 2, 3]}, schema={"model": pl.Int32, "query_id": pl.Int32})
    test = pl.DataFrame({"model": [0, 0], "query_id": [4, 5]}, schema={"model": pl.Int32, "query_id": pl.Int32})
    out = isotonic_calibrated(values, training, test)
    # training fit: 0, 0, 1, 1 at x = 0..3; p(2.5) = 1, p(0.5) = 0
    assert out["p"].to_list() == [1.0, 0.0]
    assert out["prior_match"].to_list() == [0.5, 0.5]
    # likelihoods p / P(M), (1 - p) / (1 - P(M))
    assert out["likelihood_match"].to_list() == [2.0, 0.0]
    assert out["likelihood_mismatch"].to_list() == [0.0, 2.0]


# --- estimators from the lake ------------------------------------------------------------------

def _lake(tmp_path, top_k=None, seed=3, q=24, r=30, techniques=("a", "b", "c")):
    rng = np.random.default_rng(seed)
    r = max(r, q)
    mats = {}
    for t in techniques:
        m = rng.random((q, r)).astype(np.float32)
        hit = rng.random(q) < 0.6
        m[np.arange(q)[hit], np.arange(q)[hit]] += 0.6
        mats[t] = m
    gt = GroundTruth.from_lists([[i] for i in range(q)], r, kind="test", source="test")
    lake = Lake(tmp_path / ("lake" if top_k is None else f"lake{top_k}"))
    ingest(lake, "toy", gt, [TechniqueMatrix(t, m, "test", "test") for t, m in mats.items()], source="test",
           top_k=top_k, progress=False)
    return lake, mats


def reference_estimators(m: np.ndarray) -> dict[str, np.ndarray]:
    """docs/methods.md §12 from the full matrix, in numpy."""
    m = m.astype(np.float64)
    s = -np.sort(-m, axis=1)
    s1, s2, lo = s[:, 0], s[:, 1], m.min(axis=1)
    mu, sd = m.mean(axis=1), m.std(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(s1 == lo, 0.0, 1 - (s2 - lo) / (s1 - lo))
        z = np.where(sd == 0, 0.0, (s1 - mu) / sd)
    return {"top1": s1, "margin": s1 - s2, "ratio": ratio, "zscore": z}


@pytest.mark.parametrize("top_k", [None, 3])
def test_estimators_match_numpy_full_and_top_k(tmp_path, top_k):
    lake, mats = _lake(tmp_path, top_k)
    with Engine(lake.root) as eng:
        for estimator in ("top1", "margin", "ratio", "zscore"):
            got = eng.sql("evidence/values", dataset="toy", techniques=["a", "b", "c"], evidence=estimator)
            for t, m in mats.items():
                v = got.filter(pl.col("technique") == t).sort("query_id")["value"].to_numpy()
                # the lake keeps float32 similarities; mean and sd are float64 of the float32 vector
                assert np.allclose(v, reference_estimators(m)[estimator], rtol=1e-6, atol=1e-6), (t, estimator)


def test_constant_vector_edge_rules(tmp_path):
    # a constant row: s1 = lo (ratio 0) and sd = 0 (zscore 0)
    m = np.full((3, 4), 0.5, dtype=np.float32)
    m[1] = [0.1, 0.9, 0.3, 0.2]
    gt = GroundTruth.from_lists([[0], [1], [2]], 4, kind="test", source="test")
    lake = Lake(tmp_path / "c")
    ingest(lake, "c", gt, [TechniqueMatrix("t", m, "test", "test")], source="test", progress=False)
    with Engine(lake.root) as eng:
        ratio = eng.sql("evidence/values", dataset="c", techniques=["t"], evidence="ratio")["value"].to_list()
        z = eng.sql("evidence/values", dataset="c", techniques=["t"], evidence="zscore")["value"].to_list()
    assert ratio[0] == 0.0 and ratio[2] == 0.0 and z[0] == 0.0 and z[2] == 0.0
    # row 1: s1 = .9, s2 = .3, lo = .1: ratio = 1 - .2 / .8 = .75
    assert ratio[1] == pytest.approx(0.75, abs=1e-6)


def test_confidence_table_matches_sklearn(tmp_path):
    from sklearn.metrics import auc, precision_recall_curve

    lake, _ = _lake(tmp_path)
    with Engine(lake.root) as eng:
        res = confidence_table(eng, "toy", ["a", "b", "c"], ConfidenceSettings())
    assert res.table.height == 12
    assert res.table["estimator"].to_list()[:4] == ["top1", "margin", "ratio", "zscore"]
    for (t, e), g in res.queries.group_by(["technique", "estimator"]):
        y, s, p = g["correct"].to_numpy(), g["value"].to_numpy(), g["p"].to_numpy()
        row = res.table.filter((pl.col("technique") == t) & (pl.col("estimator") == e)).row(0, named=True)
        prec, rec, _ = precision_recall_curve(y, s)
        assert row["auc_pr"] == pytest.approx(auc(rec, prec), abs=1e-12)
        assert row["auroc"] == pytest.approx(roc_auc_score(y, s), abs=1e-12)
        assert row["brier"] == pytest.approx(np.mean((p - y) ** 2), abs=1e-12)
        bins = np.minimum(np.floor(p * 10), 9)
        ece = sum((bins == b).sum() / p.size * abs(p[bins == b].mean() - y[bins == b].mean())
                  for b in np.unique(bins))
        assert row["ece"] == pytest.approx(ece, abs=1e-12)
    rel = res.reliability
    assert rel.group_by("technique", "estimator").agg(pl.col("n_bin").sum())["n_bin"].unique().to_list() == [24]


def test_auroc_one_class_is_nan(tmp_path):
    m = np.eye(4, dtype=np.float32)  # every query right
    gt = GroundTruth.from_lists([[i] for i in range(4)], 4, kind="test", source="test")
    lake = Lake(tmp_path / "o")
    ingest(lake, "o", gt, [TechniqueMatrix("t", m, "test", "test")], source="test", progress=False)
    with Engine(lake.root) as eng:
        res = confidence_table(eng, "o", ["t"], ConfidenceSettings(folds=2))
    assert res.table["auroc"].is_nan().all()
    assert (res.table["brier"] == 0).all()  # p = 1 everywhere, all correct


def test_old_lake_without_mean_sd_names_reingest(tmp_path, monkeypatch):
    """A lake ingested before score_stats kept the mean and sd (simulated by an ingest that
    writes neither column): zscore is refused naming re-ingest, the other estimators work."""
    import vpr_analytics.ingest.top_k as top_k

    plain = top_k._stats

    def old_stats(*args, **kwargs):
        stats = plain(*args, **kwargs)
        del stats["mean_similarity"], stats["sd_similarity"]
        return stats

    monkeypatch.setattr(top_k, "_stats", old_stats)
    lake, _ = _lake(tmp_path)
    monkeypatch.undo()
    runner = CliRunner()
    for args in (["confidence", "-d", "toy"], ["select", "-d", "toy", "-t", "a,b", "--estimator", "auto"],
                 ["switchhit", "-d", "toy", "-t", "a,b", "--evidence", "zscore"],
                 ["evidence", "-d", "toy", "-t", "a", "--evidence", "zscore", "--calibration", "raw"]):
        res = runner.invoke(cli, ["--lake", str(lake.root), *args])
        assert res.exit_code != 0 and "re-ingest" in str(res.exception), args
    with Engine(lake.root) as eng:
        res = confidence_table(eng, "toy", ["a", "b"], ConfidenceSettings(estimator="margin"))  # needs no mu, sd
    assert res.table.height == 2
    # re-ingest fills them
    lake2, _ = _lake(tmp_path / "again")
    with Engine(lake2.root) as eng:
        assert confidence_table(eng, "toy", ["a", "b"], ConfidenceSettings(estimator="zscore")).table.height == 2


# --- calibrated selection ----------------------------------------------------------------------

def test_choose_argmax_and_cascade_hand_worked():
    # 3 members x 3 queries
    p = np.array([[0.4, 0.9, 0.2],
                  [0.7, 0.3, 0.2],
                  [0.7, 0.95, 0.1]])
    chosen, cost = choose(p, "argmax", 0.5)
    assert chosen.tolist() == [1, 2, 0] and cost.tolist() == [3, 3, 3]  # ties (0.7, 0.7; 0.2, 0.2): input order
    chosen, cost = choose(p, "cascade", 0.5)
    # q0: member 0 0.4 <= .5, member 1 0.7 > .5 -> 1 after 2 runs; q1: member 0 at once; q2: none -> argmax 0, cost 3
    assert chosen.tolist() == [1, 0, 0] and cost.tolist() == [2, 1, 3]


def _ref_selection(prob, members, mode, theta):
    rows = [prob.techniques.index(t) for t in members]
    p = prob.outer["margin"][rows]
    out = []
    for q in range(p.shape[1]):
        if mode == "cascade":
            acc = [i for i in range(len(rows)) if p[i, q] > theta]
            if acc:
                out.append((acc[0], acc[0] + 1))
                continue
        best = max(range(len(rows)), key=lambda i: (p[i, q], -i))
        out.append((best, len(rows)))
    return out


@pytest.mark.parametrize("mode", ["argmax", "cascade"])
def test_selection_decisions_and_summary(tmp_path, mode):
    lake, _ = _lake(tmp_path, q=40)
    members = ["c", "a", "b"]
    with Engine(lake.root) as eng:
        cfg = SelectSettings(mode=mode)
        prob = probabilities(eng, "toy", members, cfg)
        d = decide(prob, members, cfg)
        table = summary(eng, prob, members, d, mode)
    want = _ref_selection(prob, members, mode, 0.5)
    assert d["chosen"].to_list() == [members[w[0]] for w in want]
    assert d["techniques_run"].to_list() == [w[1] for w in want]
    assert table["system"].to_list() == [f"select_{mode}", "c", "a", "b", "oracle"]
    correct = {t: prob.correct[prob.techniques.index(t)] for t in members}
    oracle = np.any([correct[t] for t in members], axis=0)
    best = max(members, key=lambda t: (correct[t].sum(), -members.index(t)))
    first = table.row(0, named=True)
    assert first["best_member"] == best and table["n_correct"][4] == oracle.sum()
    share = (first["n_correct"] - correct[best].sum()) / (oracle.sum() - correct[best].sum())
    assert first["oracle_gain_share"] == pytest.approx(share)
    sel = d["correct"].to_numpy()
    assert first["n_first_only"] == int((sel & ~correct[best]).sum())
    assert first["n_second_only"] == int((~sel & correct[best]).sum())


def test_auto_estimator_is_chosen_without_the_test_fold(tmp_path):
    lake, _ = _lake(tmp_path, q=48)
    with Engine(lake.root) as eng:
        cfg = SelectSettings(estimator="auto")
        prob = probabilities(eng, "toy", ["a", "b", "c"], cfg)
        d = decide(prob, ["a", "b", "c"], cfg)
        # flipping the outcomes of fold 0's queries must not change the estimator chosen for fold 0
        f0 = prob.fold == 0
        flipped = prob.correct.copy()
        flipped[:, f0] = ~flipped[:, f0]
        prob.correct = flipped
        d2 = decide(prob, ["a", "b", "c"], cfg)
    per_fold = d.group_by("fold").agg(pl.col("estimator").n_unique())
    assert per_fold["estimator"].to_list() == [1] * per_fold.height
    assert d.filter(pl.col("fold") == 0)["estimator"][0] == d2.filter(pl.col("fold") == 0)["estimator"][0]


# --- CLI and storage ---------------------------------------------------------------------------

def _csv(res):
    return list(csv.DictReader(io.StringIO(res.stdout)))


def test_cli_confidence_and_select_store_results(tmp_path):
    lake, _ = _lake(tmp_path, q=40)
    run = CliRunner()
    res = run.invoke(cli, ["--lake", str(lake.root), "confidence", "-d", "toy", "--format", "csv"])
    assert res.exit_code == 0, res.output
    rows = _csv(res)
    assert len(rows) == 12 and {"technique", "estimator", "auc_pr", "auroc", "ece", "brier"} <= set(rows[0])
    res = run.invoke(cli, ["--lake", str(lake.root), "select", "-d", "toy", "-t", "b,a,c", "--mode", "cascade",
                           "--format", "csv"])
    assert res.exit_code == 0, res.output
    rows = _csv(res)
    assert [r["system"] for r in rows] == ["select_cascade", "b", "a", "c", "oracle"]
    assert {"n_correct", "accuracy", "cost", "oracle_gain_share"} <= set(rows[0])
    res = run.invoke(cli, ["--lake", str(lake.root), "select", "-d", "toy", "--all-combinations", "2",
                           "--format", "csv"])
    assert res.exit_code == 0, res.output
    assert len(_csv(res)) == 3
    with Engine(lake.root) as eng:
        assert eng.query("SELECT count(*) FROM confidence_quality").item() == 12
        assert eng.query("SELECT count(*) FROM selection_summary").item() == 5
        board = eng.query("SELECT DISTINCT system FROM system_outcomes WHERE family = 'selection' ORDER BY 1")
    assert board["system"].to_list() == ["select_cascade:a+b", "select_cascade:a+c", "select_cascade:b+a+c",
                                         "select_cascade:b+c"] or len(board) == 4
    res = run.invoke(cli, ["--lake", str(lake.root), "leaderboard", "-d", "toy", "--format", "csv"])
    assert res.exit_code == 0 and "selection" in res.stdout


@pytest.mark.parametrize("args, message", [
    (["select", "-d", "toy", "-t", "a"], "at least 2"),
    (["select", "-d", "toy", "-t", "a,a,b"], "more than once"),
    (["select", "-d", "toy", "-t", "a,b", "--mode", "vote"], "--mode"),
    (["select", "-d", "toy", "-t", "a,b", "--threshold", "2"], "--threshold"),
    (["confidence", "-d", "toy", "--estimator", "best"], "--estimator"),
    (["confidence", "-d", "toy", "--calibration", "minmax"], "--calibration"),
    (["evidence", "-d", "toy", "-t", "a", "--calibration", "isotonic"], "no bins"),
])
def test_cli_errors(tmp_path, args, message):
    lake, _ = _lake(tmp_path)
    res = CliRunner().invoke(cli, ["--lake", str(lake.root), *args])
    assert res.exit_code != 0
    assert message in res.output + str(res.exception)


def test_switchhit_isotonic_swaps_the_posterior(tmp_path):
    from vpr_analytics.analytics.switchhit import prepare
    from vpr_analytics.settings import SwitchHitSettings

    lake, _ = _lake(tmp_path, q=40)
    with Engine(lake.root) as eng:
        iso = prepare(eng, "toy", ["a", "b", "c"], SwitchHitSettings(calibration="isotonic", evidence="margin"))
        prob = probabilities(eng, "toy", ["a", "b", "c"], SelectSettings(estimator="margin"))
        for ranking in ("query", "dataset"):
            prepare(eng, "toy", ["a", "b", "c"], SwitchHitSettings(calibration="isotonic", ranking=ranking))
    # the same cross-validated isotonic p as calibrated selection's
    assert np.array_equal(iso.posterior, prob.outer["margin"])


def test_report_confidence_section(tmp_path):
    lake, _ = _lake(tmp_path, q=40)
    run = CliRunner()
    for args in (["metrics", "-d", "toy"], ["confidence", "-d", "toy"], ["switchhit", "-d", "toy", "-t", "b,a,c"],
                 ["select", "-d", "toy", "-t", "b,a,c"], ["select", "-d", "toy", "-t", "b,a,c", "--mode", "cascade"]):
        res = run.invoke(cli, ["--lake", str(lake.root), *args])
        assert res.exit_code == 0, (args, res.output)
    out = tmp_path / "report.html"
    res = run.invoke(cli, ["--lake", str(lake.root), "report", "-d", "toy", "--out", str(out)])
    assert res.exit_code == 0, res.output
    html = out.read_text()
    for name in ("confidence-auc", "confidence-reliability", "selection-vs-switchhit"):
        assert name in html, name
    from vpr_analytics.report.data import ReportData
    from vpr_analytics.report.sections.confidence import against_switchhit

    with Engine(lake.root) as eng:
        ((_, table, _),) = against_switchhit(ReportData(eng, lake, ["toy"]), ["toy"])
    assert table["system"].to_list() == ["select_cascade (margin, isotonic)", "switchhit (docs/methods.md §4 defaults)",
                                         "select_argmax (margin, isotonic)"]
