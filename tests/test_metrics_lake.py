"""Per-technique metrics from a lake (R@N, mAP, PR metrics) against numpy on matrices; `vpr metrics` CLI."""

from __future__ import annotations

import csv
import io
import json
import math
import tempfile
import warnings
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from click.testing import CliRunner
from conftest import build_lake
from hypothesis import example, given, settings
from hypothesis import strategies as st
from reference import metrics as ref
from sklearn.metrics import average_precision_score

from vpr_analytics.analytics.metrics import (
    TECHNIQUE_COLUMNS,
    UndefinedMetricWarning,
    mean_average_precision,
    recall_at_n,
    technique_metrics,
)
from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError

# Three queries x five refs.
#   q0: sims 0.5 0.9 0.9 0.1 0.7, GT {2, 3}: ranked refs 1, 2 (tie with 1, higher id), 4, 0, 3
#       GT ranks 2 and 5 -> AP = (1/2)(1/2 + 2/5) = 0.45; top-1 ref 1 is wrong; first correct rank 2
#   q1: all sims 0.2, GT {0}: ties go to ref 0 -> rank 1, AP = 1, correct, top-1 score 0.2
#   q2: sims 0.3 0.1 0 0 0, GT empty: wrong, not in mAP, still in the R@N denominator
# accuracy = 1/3; R@5 = R@10 = R@20 = 2/3; mAP = (0.45 + 1)/2 = 0.725
# PR (scores q0 0.9 wrong, q1 0.2 correct, q2 0.3 wrong), threshold ascending:
#   t=0.2: PP 3, TP 1 -> P 1/3, R 1;  t=0.3: P 0, R 0;  t=0.9: P 0, R 0;  final P 1, R 0
#   AUC = only the step R 0 -> 1 has width: (1/3 + 0)/2 * 1 = 1/6
#   PR0 = 0 -> RP100 = 0, EP = 0; F1: t=0.2 2*(1/3)/(4/3) = 1/2; P = R = 0 points have none -> 1/2
# recall base 'queries' (2 queries have GT): R at t=0.2 is 1/2 -> AUC = (1/3)/2 * 1/2 = 1/12,
#   F1 = 2*(1/3)(1/2)/(5/6) = 2/5
HAND_SIM = np.array([[0.5, 0.9, 0.9, 0.1, 0.7], [0.2] * 5, [0.3, 0.1, 0, 0, 0]])
HAND_GT = [[2, 3], [0], []]


def lake_of(tmp: Path, matrices: dict[str, np.ndarray], gt: list[list[int]], dataset: str = "toy"):
    return build_lake(tmp / "lake", dataset, matrices, gt)


def test_hand_worked_technique(make_lake):
    lake = make_lake("toy", {"hand": HAND_SIM}, HAND_GT)
    with Engine(lake.root) as eng:
        out = technique_metrics(eng, "toy")
        assert out.columns == TECHNIQUE_COLUMNS
        assert out.row(0, named=True) == pytest.approx({
            "technique": "hand", "n_queries": 3, "accuracy": 1 / 3, "r_at_5": 2 / 3, "r_at_10": 2 / 3,
            "r_at_20": 2 / 3, "auc_pr": 1 / 6, "pr0": 0, "rp100": 0, "ep": 0, "f1_max": 0.5, "map": 0.725})
        queries = technique_metrics(eng, "toy", recall_base="queries").row(0, named=True)
        assert (queries["auc_pr"], queries["f1_max"], queries["r_at_5"]) == pytest.approx((1 / 12, 0.4, 2 / 3))
        r = recall_at_n(eng, "toy", [1, 2, 5])
        assert r["recall"].to_list() == pytest.approx([1 / 3, 2 / 3, 2 / 3])  # q0's GT is at rank 2
        assert mean_average_precision(eng, "toy")["n_queries_with_gt"].to_list() == [2]


def test_technique_subset_and_ns(make_lake):
    lake = make_lake("toy", {"a": HAND_SIM, "b": HAND_SIM[:, ::-1].copy()}, HAND_GT)
    with Engine(lake.root) as eng:
        out = technique_metrics(eng, "toy", ["b"], ns=(1, 2))
        assert out.columns == ["technique", "n_queries", "accuracy", "r_at_2", "auc_pr", "pr0", "rp100",
                               "ep", "f1_max", "map"]
        assert out["technique"].to_list() == ["b"]
        with pytest.raises(VprError, match="no technique 'c'"):
            technique_metrics(eng, "toy", ["c"])
        with pytest.raises(VprError, match="no outcomes for dataset 'nope'"):
            technique_metrics(eng, "nope")
        with pytest.raises(VprError, match="N >= 1"):
            technique_metrics(eng, "toy", ns=(0, 5))


def test_no_gt_at_all_is_nan_with_warning(make_lake):
    lake = make_lake("toy", {"a": HAND_SIM}, [[], [], []])
    with Engine(lake.root) as eng, pytest.warns(UndefinedMetricWarning, match="map is undefined"):
        row = technique_metrics(eng, "toy").row(0, named=True)
    assert row["accuracy"] == 0 and math.isnan(row["map"]) and math.isnan(row["auc_pr"])


matrices = st.tuples(st.integers(1, 5), st.integers(1, 6), st.integers(1, 3)).flatmap(
    lambda qrt: st.tuples(
        st.lists(st.lists(st.lists(st.integers(0, 3), min_size=qrt[1], max_size=qrt[1]),  # ties
                          min_size=qrt[0], max_size=qrt[0]), min_size=qrt[2], max_size=qrt[2]),
        st.lists(st.sets(st.integers(0, qrt[1] - 1), max_size=3), min_size=qrt[0], max_size=qrt[0]),
        st.sampled_from(["all", "queries"]),
    ))


@settings(max_examples=25, deadline=None)
@given(matrices)
@example(([[[1, 0], [0, 1]]], [{0}, {1}], "all"))  # all correct
@example(([[[0, 1], [1, 0]]], [{0}, {1}], "all"))  # none correct
@example(([[[2, 2, 1]]], [{1, 2}], "queries"))  # a single query, tied top-1
def test_technique_metrics_match_numpy_reference(case):
    mats, gt_sets, recall_base = case
    gt = [sorted(g) for g in gt_sets]
    sims = {f"t{i}": np.array(m, dtype=float) for i, m in enumerate(mats)}
    with tempfile.TemporaryDirectory() as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore", UndefinedMetricWarning)
        lake = lake_of(Path(tmp), sims, gt)
        with Engine(lake.root) as eng:
            out = technique_metrics(eng, "toy", recall_base=recall_base)
    assert out["technique"].to_list() == sorted(sims)
    for row in out.iter_rows(named=True):
        want = ref.technique_row(sims[row["technique"]], gt, recall_base)
        for key, value in want.items():
            assert row[key] == pytest.approx(value, abs=1e-12, nan_ok=True), key
        assert row["accuracy"] <= row["r_at_5"] <= row["r_at_10"] <= row["r_at_20"] <= 1


@settings(max_examples=12, deadline=None)
@given(st.integers(1, 4), st.integers(2, 7), st.randoms(use_true_random=False))
def test_map_matches_sklearn_without_ties(n_queries, n_refs, rnd):
    # sklearn's average_precision_score groups tied scores, so compare on tie-free rows only
    sims = {f"t{i}": np.array([rnd.sample(range(100), n_refs) for _ in range(n_queries)], dtype=float)
            for i in range(3)}
    gt = [sorted(rnd.sample(range(n_refs), rnd.randint(1, n_refs))) for _ in range(n_queries)]
    with tempfile.TemporaryDirectory() as tmp:
        with Engine(lake_of(Path(tmp), sims, gt).root) as eng:
            got = mean_average_precision(eng, "toy")
    assert got["technique"].to_list() == sorted(sims)
    for technique, value in got.select("technique", "map").iter_rows():
        sim = sims[technique]
        want = np.mean([average_precision_score(np.isin(np.arange(n_refs), g), sim[q]) for q, g in enumerate(gt)])
        assert value == pytest.approx(want, abs=1e-12)


def run(lake, *args):
    return CliRunner().invoke(cli, ["--lake", str(lake.root), *args])


def test_cli_metrics_columns_formats_and_result_table(make_lake):
    lake = make_lake("toy", {"hand": HAND_SIM, "flat": np.zeros((3, 5))}, HAND_GT)
    res = run(lake, "metrics", "--dataset", "toy", "--format", "csv")
    assert res.exit_code == 0, res.output
    rows = list(csv.reader(io.StringIO(res.stdout)))
    assert rows[0] == TECHNIQUE_COLUMNS
    assert [r[0] for r in rows[1:]] == ["flat", "hand"]
    hand = dict(zip(rows[0], rows[2], strict=True))
    assert float(hand["map"]) == pytest.approx(0.725) and float(hand["auc_pr"]) == pytest.approx(1 / 6)

    res = run(lake, "metrics", "-d", "toy", "-t", "hand", "--recall-base", "queries", "--format", "json")
    assert res.exit_code == 0, res.output
    (obj,) = json.loads(res.stdout)
    assert list(obj) == TECHNIQUE_COLUMNS and obj["auc_pr"] == pytest.approx(1 / 12)

    res = run(lake, "metrics", "-d", "toy")  # table format
    assert res.exit_code == 0 and "auc_pr" in res.stdout and "hand" in res.stdout

    saved = run(lake, "sql", "--format", "csv",
                "SELECT recall_base, technique, map FROM technique_metrics ORDER BY recall_base, technique")
    assert saved.exit_code == 0, saved.output
    assert [r[:2] for r in csv.reader(io.StringIO(saved.stdout))][1:] == [
        ["all", "flat"], ["all", "hand"], ["queries", "flat"], ["queries", "hand"]]


def test_cli_pr_curve_and_errors(make_lake):
    lake = make_lake("toy", {"hand": HAND_SIM}, HAND_GT)
    res = run(lake, "pr-curve", "-d", "toy", "-t", "hand", "--format", "csv")
    assert res.exit_code == 0, res.output
    curve = pl.read_csv(io.StringIO(res.stdout))
    assert curve.columns == ["technique", "threshold", "precision", "recall"]
    assert curve["recall"].to_list() == pytest.approx([1, 0, 0, 0])
    assert curve["precision"].to_list() == pytest.approx([1 / 3, 0, 0, 1])
    for args, message in ((["metrics", "-d", "nope"], "unknown dataset"),
                          (["metrics", "-d", "toy", "-t", "zzz"], "unknown technique"),
                          (["pr-curve", "-d", "toy", "-t", "zzz"], "unknown technique")):
        res = run(lake, *args)
        assert res.exit_code == 1 and isinstance(res.exception, VprError) and message in str(res.exception)
