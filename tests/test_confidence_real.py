"""docs/methods.md §12 on VPR-Bench's SPEDTEST: 40 rows, AUC-PR and AUROC equal to scikit-learn's."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest
from sklearn.metrics import auc, precision_recall_curve, roc_auc_score

from vpr_analytics.analytics.confidence import confidence_table
from vpr_analytics.analytics.selection import decide, probabilities, summary
from vpr_analytics.engine import Engine
from vpr_analytics.settings import ConfidenceSettings, SelectSettings


def test_spedtest_estimators_equal_sklearn(real_lake):
    with Engine(real_lake.root) as eng:
        techs = eng.query("SELECT DISTINCT technique FROM outcomes WHERE dataset = 'spedtest'")["technique"].to_list()
        res = confidence_table(eng, "spedtest", techs, ConfidenceSettings())
    assert res.table.height == 40
    for (t, e), g in res.queries.group_by(["technique", "estimator"]):
        y, s = g["correct"].to_numpy(), g["value"].to_numpy()
        prec, rec, _ = precision_recall_curve(y, s)
        row = res.table.filter((pl.col("technique") == t) & (pl.col("estimator") == e)).row(0, named=True)
        assert row["auc_pr"] == pytest.approx(auc(rec, prec), abs=1e-9)
        assert row["auroc"] == pytest.approx(roc_auc_score(y, s), abs=1e-9)
        assert 0 <= row["ece"] <= 1 and 0 <= row["brier"] <= 1


def test_spedtest_selection_summary_is_consistent(real_lake):
    members = ["netvlad", "amosnet", "cohog"]
    with Engine(real_lake.root) as eng:
        cfg = SelectSettings(estimator="auto", mode="cascade")
        prob = probabilities(eng, "spedtest", members, cfg)
        d = decide(prob, members, cfg)
        table = summary(eng, prob, members, d, "cascade")
    assert d.height == 607 and set(d["estimator"].unique()) <= {"top1", "margin", "ratio", "zscore"}
    row = table.row(0, named=True)
    assert row["n_correct"] == int(d["correct"].sum())
    assert 1 <= row["cost"] <= 3
    assert row["best_member"] == "amosnet"
    assert np.isfinite(row["oracle_gain_share"])


@pytest.mark.parametrize("dataset, techniques, mode, n_correct", [
    ("spedtest", "calc,hog,netvlad", "argmax", 436),
    ("spedtest", "netvlad,amosnet,cohog", "argmax", 501),
    ("spedtest", "netvlad,amosnet,cohog", "cascade", 473),
    ("corridor", "cohog,hybridnet,calc", "argmax", 93),
])
def test_readme_selection_rows(real_lake, dataset, techniques, mode, n_correct):
    """The README's table of calibrated selection (nested estimator choice, isotonic)."""
    members = techniques.split(",")
    with Engine(real_lake.root) as eng:
        cfg = SelectSettings(estimator="auto", mode=mode)
        prob = probabilities(eng, dataset, members, cfg)
        assert int(decide(prob, members, cfg)["correct"].sum()) == n_correct
