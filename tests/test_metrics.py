"""PR metrics of SPEC 1 over system outcomes: hand-worked cases, numpy and sklearn oracles, edge rules."""

from __future__ import annotations

import math
import warnings

import numpy as np
import polars as pl
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from reference import metrics as ref
from sklearn.metrics import auc, precision_recall_curve

from vpr_analytics.analytics.metrics import (
    CURVE_COLUMNS,
    SYSTEM_COLUMNS,
    UndefinedMetricWarning,
    pr_curve_points,
    system_metrics,
)
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError


@pytest.fixture(scope="module")
def engine(tmp_path_factory) -> Engine:
    """An engine over an empty lake: the PR statistics read only registered frames."""
    return Engine(tmp_path_factory.mktemp("empty_lake"))


def frame(system: str, correct: list[bool], score: list[float]) -> pl.DataFrame:
    return pl.DataFrame({"system": [system] * len(correct), "query_id": list(range(len(correct))),
                         "correct": correct, "score": [float(v) for v in score]},
                        schema={"system": pl.String, "query_id": pl.Int64, "correct": pl.Boolean, "score": pl.Float64})


def quiet(fn, *args, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UndefinedMetricWarning)
        return fn(*args, **kw)


# Four queries: scores 0.9, 0.8, 0.8, 0.1, correct T, F, T, T (3 correct).
# Points, threshold ascending:  t=0.1: PP 4, TP 3 -> P 3/4, R 1
#                               t=0.8: PP 3, TP 2 -> P 2/3, R 2/3
#                               t=0.9: PP 1, TP 1 -> P 1,   R 1/3
#                               final:             P 1,   R 0
# AUC = [0,1/3] (1+1)/2*1/3 + [1/3,2/3] (1+2/3)/2*1/3 + [2/3,1] (2/3+3/4)/2*1/3
#     = 24/72 + 20/72 + 17/72 = 61/72
# PR0 = 1 (t=0.9); RP100 = largest recall at P = 1 = 1/3; EP = (1 + 1/3)/2 = 2/3
# F1: t=0.1: 2*3/4*1/(7/4) = 6/7; t=0.8: 2/3; t=0.9: 2*1/3/(4/3) = 1/2; final 0 -> 6/7
FOUR = frame("four", [True, False, True, True], [0.9, 0.8, 0.8, 0.1])


def test_hand_worked_four_queries(engine):
    points = pr_curve_points(engine, FOUR)
    assert points.columns == CURVE_COLUMNS
    assert points["threshold"].to_list() == [0.1, 0.8, 0.9, None]
    assert points["precision"].to_list() == pytest.approx([3 / 4, 2 / 3, 1, 1])
    assert points["recall"].to_list() == pytest.approx([1, 2 / 3, 1 / 3, 0])
    row = system_metrics(engine, FOUR).row(0, named=True)
    assert list(row) == SYSTEM_COLUMNS
    assert row == pytest.approx({"system": "four", "n_queries": 4, "n_correct": 3, "accuracy": 0.75,
                                 "auc_pr": 61 / 72, "pr0": 1, "rp100": 1 / 3, "ep": 2 / 3, "f1_max": 6 / 7})


def test_hand_worked_recall_base_queries(engine):
    # the same four queries, but 4 queries have GT: recalls 3/4, 1/2, 1/4, 0
    # AUC = 1*1/4 + (1+2/3)/2*1/4 + (2/3+3/4)/2*1/4 = 24/96 + 20/96 + 17/96 = 61/96
    # RP100 = 1/4, EP = 5/8; F1: t=0.1 2*3/4*3/4/(3/2) = 3/4; t=0.8 (2/3)/(7/6) = 4/7; t=0.9 0.5/1.25 = 2/5
    row = system_metrics(engine, FOUR, recall_base="queries", n_with_gt=4).row(0, named=True)
    assert row == pytest.approx({"system": "four", "n_queries": 4, "n_correct": 3, "accuracy": 0.75,
                                 "auc_pr": 61 / 96, "pr0": 1, "rp100": 1 / 4, "ep": 5 / 8, "f1_max": 3 / 4})
    points = pr_curve_points(engine, FOUR, recall_base="queries", n_with_gt=4)
    assert points["recall"].to_list() == pytest.approx([3 / 4, 1 / 2, 1 / 4, 0])


def test_hand_worked_pr0_below_one(engine):
    # scores 3, 3, 1; correct F, T, T. t=1: P 2/3, R 1; t=3: P 1/2, R 1/2; final P 1, R 0
    # PR0 = 1/2 < 1 -> RP100 = 0, EP = 1/4; AUC = (1+1/2)/2*1/2 + (1/2+2/3)/2*1/2 = 3/8 + 7/24 = 2/3
    # F1: t=1: 2*(2/3)/(5/3) = 4/5; t=3: 1/2 -> 4/5
    row = system_metrics(engine, frame("s", [False, True, True], [3, 3, 1])).row(0, named=True)
    assert row == pytest.approx({"system": "s", "n_queries": 3, "n_correct": 2, "accuracy": 2 / 3,
                                 "auc_pr": 2 / 3, "pr0": 0.5, "rp100": 0, "ep": 0.25, "f1_max": 0.8})


def test_systems_are_measured_separately_and_sorted(engine):
    both = pl.concat([frame("zeta", [True, False], [2, 1]), FOUR])
    out = system_metrics(engine, both)
    assert out["system"].to_list() == ["four", "zeta"]
    assert out.filter(pl.col("system") == "four")["auc_pr"][0] == pytest.approx(61 / 72)
    # zeta: t=1: P 1/2, R 1; t=2: P 1, R 1 -> PR0 = 1, RP100 = 1, EP = 1
    assert out.filter(pl.col("system") == "zeta").select("pr0", "rp100", "ep").row(0) == (1.0, 1.0, 1.0)


def test_none_correct_gives_nan_with_warning_not_a_crash(engine):
    none = frame("none", [False, False, False], [1, 2, 2])
    with pytest.warns(UndefinedMetricWarning, match="auc_pr is undefined"):
        row = system_metrics(engine, none).row(0, named=True)
    assert math.isnan(row["auc_pr"]) and math.isnan(row["f1_max"])
    # precision is still defined: 0 at the top threshold, hence PR0 = 0 and RP100 = 0 by rule
    assert (row["accuracy"], row["pr0"], row["rp100"], row["ep"]) == (0.0, 0.0, 0.0, 0.0)
    with pytest.warns(UndefinedMetricWarning, match="recall is undefined"):
        points = pr_curve_points(engine, none)
    assert points["recall"].is_nan().all()
    # under the `queries` base with 2 queries having GT, recall is 0, so everything is defined
    row = system_metrics(engine, none, recall_base="queries", n_with_gt=2).row(0, named=True)
    assert (row["auc_pr"], row["f1_max"]) == (0.0, 0.0)


def test_no_query_with_gt_under_queries_base_is_nan(engine):
    with pytest.warns(UndefinedMetricWarning):
        row = system_metrics(engine, frame("s", [False], [1.0]), recall_base="queries", n_with_gt=0).row(0, named=True)
    assert math.isnan(row["auc_pr"]) and row["pr0"] == 0.0


def test_all_correct_and_single_query(engine):
    # all correct, scores 1, 2: t=1 P 1 R 1, t=2 P 1 R 1/2, final -> AUC 1, EP 1, F1max 1
    row = system_metrics(engine, frame("all", [True, True], [1, 2])).row(0, named=True)
    assert (row["auc_pr"], row["pr0"], row["rp100"], row["ep"], row["f1_max"]) == (1.0, 1.0, 1.0, 1.0, 1.0)
    # one correct query: points (t, 1, 1) and (final, 1, 0): AUC = 1
    row = system_metrics(engine, frame("one", [True], [0.3])).row(0, named=True)
    assert (row["n_queries"], row["accuracy"], row["auc_pr"], row["ep"]) == (1, 1.0, 1.0, 1.0)


def test_empty_frame_gives_empty_result(engine):
    empty = frame("x", [], [])
    out = system_metrics(engine, empty)
    assert out.columns == SYSTEM_COLUMNS and out.height == 0


@pytest.mark.parametrize("bad, message", [
    (FOUR.drop("score"), "columns missing"),
    (FOUR.with_columns(pl.lit(float("nan")).alias("score")), "NaN or infinite"),
    (pl.concat([FOUR, FOUR]), "more than once"),
    (FOUR.with_columns(pl.lit(None, pl.Boolean).alias("correct")), "null values"),
])
def test_bad_outcomes_are_refused(engine, bad, message):
    with pytest.raises(VprError, match=message):
        system_metrics(engine, bad)


def test_bad_recall_base_is_refused(engine):
    with pytest.raises(VprError, match="unknown recall base"):
        system_metrics(engine, FOUR, recall_base="some")
    with pytest.raises(VprError, match="needs n_with_gt"):
        system_metrics(engine, FOUR, recall_base="queries")
    with pytest.raises(VprError, match="less than the 3 correct"):
        system_metrics(engine, FOUR, recall_base="queries", n_with_gt=2)


outcome_vectors = st.integers(1, 12).flatmap(lambda n: st.tuples(
    st.lists(st.booleans(), min_size=n, max_size=n),
    st.lists(st.integers(0, 4), min_size=n, max_size=n),  # integer scores: many ties
    st.integers(0, 3),  # queries with GT beyond the correct ones (recall base 'queries')
))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(outcome_vectors)
@example(([True] * 5, [1, 1, 2, 3, 3], 0))  # all correct
@example(([False] * 4, [2, 2, 2, 0], 1))  # none correct
@example(([True], [0], 0))  # a single query
@example(([False], [3], 0))
def test_sql_matches_numpy_and_sklearn(engine, case):
    correct, score, extra = case
    y, s = np.array(correct), np.array(score, dtype=float)
    data = frame("sys", correct, [float(v) for v in score])
    for base_name, base in (("all", None), ("queries", int(y.sum()) + extra)):
        points = quiet(pr_curve_points, engine, data, recall_base=base_name, n_with_gt=base)
        t, p, r = ref.pr_curve(y, s, base)
        assert points["threshold"].to_numpy()[:-1] == pytest.approx(t[:-1])
        np.testing.assert_allclose(points["precision"].to_numpy(), p, rtol=0, atol=1e-12)
        np.testing.assert_allclose(points["recall"].to_numpy(), r, rtol=0, atol=1e-12)
        got = quiet(system_metrics, engine, data, recall_base=base_name, n_with_gt=base).row(0, named=True)
        want = ref.pr_summary(y, s, base)
        for key, value in want.items():
            assert got[key] == pytest.approx(value, abs=1e-12, nan_ok=True), key
        assert got["n_correct"] == int(y.sum()) and got["n_queries"] == y.size
        assert 0 <= got["ep"] <= 1
    if y.any():  # sklearn's convention for no positive (recall 1) differs on purpose: SPEC says NaN
        sk_p, sk_r, sk_t = precision_recall_curve(y, s)
        points = pr_curve_points(engine, data)
        np.testing.assert_allclose(points["precision"].to_numpy(), sk_p, atol=1e-12)
        np.testing.assert_allclose(points["recall"].to_numpy(), sk_r, atol=1e-12)
        np.testing.assert_allclose(points["threshold"].to_numpy()[:-1], sk_t)
        got = system_metrics(engine, data).row(0, named=True)
        assert got["auc_pr"] == pytest.approx(auc(sk_r, sk_p), abs=1e-12)
        assert got["pr0"] == pytest.approx(sk_p[-2])
        with np.errstate(invalid="ignore"):
            f1 = np.nan_to_num(2 * sk_p * sk_r / (sk_p + sk_r))
        assert got["f1_max"] == pytest.approx(f1.max(), abs=1e-12)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(outcome_vectors, st.integers(0, 3))
def test_invariants(engine, case, shift):
    correct, score, _ = case
    data = frame("sys", correct, [float(v) for v in score])
    base = quiet(system_metrics, engine, data).row(0, named=True)
    # a monotone transform of the scores changes no metric
    moved = quiet(system_metrics, engine, data.with_columns(pl.col("score") * 2 + shift)).row(0, named=True)
    assert moved == pytest.approx(base, nan_ok=True)
    for key in ("accuracy", "auc_pr", "pr0", "rp100", "ep", "f1_max"):
        assert math.isnan(base[key]) or 0 <= base[key] <= 1, key
    assert base["rp100"] == 0 or base["pr0"] == 1
    # precision at the lowest threshold is the accuracy
    points = quiet(pr_curve_points, engine, data)
    assert points["precision"][0] == pytest.approx(base["accuracy"])


def test_metrics_sql_is_portable_to_spark():
    sqlglot = pytest.importorskip("sqlglot")
    from vpr_analytics import sqlfiles

    names = [n for n in sqlfiles.available() if n.startswith("metrics/")]
    assert {"metrics/recall_at_n", "metrics/pr_curve", "metrics/pr_summary", "metrics/average_precision"} <= set(names)
    for name in names:
        if sqlfiles.load(name, dialect="spark").dialect == "spark":
            continue  # a Spark override (tests/test_sql_inputs.py checks it means the same)
        sqlglot.transpile(sqlfiles.load(name).text, read="duckdb", write="spark",
                          unsupported_level=sqlglot.ErrorLevel.RAISE)
