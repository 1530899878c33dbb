"""Every metric of all 10 VPR-Bench techniques on SPEDTEST and Corridor against the numpy reference
computed from the raw precomputed matrices (skipped when ../shared is absent)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import VPRBENCH, require_shared
from reference import metrics as ref
from sklearn.metrics import auc, precision_recall_curve

from vpr_analytics.analytics.metrics import TECHNIQUE_COLUMNS, UndefinedMetricWarning, technique_metrics
from vpr_analytics.engine import Engine
from vpr_analytics.ingest.safe_pickle import load_npy
from vpr_analytics.slug import slugify

TECHNIQUES = ["alexnet_vpr", "amosnet", "ap-gem-r101", "calc", "cohog", "densevlad", "hog", "hybridnet",
              "netvlad", "regionvlad"]


def raw_inputs(folder: str) -> tuple[list[list[int]], dict[str, np.ndarray]]:
    """GT lists and float32 similarity matrices straight from the VPR-Bench files."""
    gt_rows = load_npy(VPRBENCH / "datasets" / folder / "ground_truth_new.npy")
    gt = [[] for _ in range(len(gt_rows))]
    for query_id, refs in gt_rows:
        gt[int(query_id)] = sorted(int(r) for r in np.atleast_1d(refs))
    sims = {}
    for tech in sorted((VPRBENCH / "precomputed_matches" / folder).iterdir()):
        data = load_npy(tech / "precomputed_data_corrected.npy")
        sims[slugify(tech.name)] = np.asarray(data[3], dtype=np.float32)  # the lake stores float32
    return gt, sims


@pytest.mark.slow
@pytest.mark.parametrize("folder", ["SPEDTEST", "corridor"])
@pytest.mark.parametrize("recall_base", ["all", "queries"])
def test_real_metrics_match_numpy_reference(real_lake, folder, recall_base):
    require_shared(VPRBENCH)
    gt, sims = raw_inputs(folder)
    assert sorted(sims) == TECHNIQUES
    with Engine(real_lake.root) as eng, warnings.catch_warnings():
        warnings.simplefilter("error", UndefinedMetricWarning)  # every metric is defined on real data
        out = technique_metrics(eng, slugify(folder), recall_base=recall_base)
    assert out.columns == TECHNIQUE_COLUMNS
    assert out["technique"].to_list() == TECHNIQUES
    for row in out.iter_rows(named=True):
        want = ref.technique_row(sims[row["technique"]], gt, recall_base)
        for key, value in want.items():
            assert row[key] == pytest.approx(value, rel=1e-9, abs=1e-12), (row["technique"], key)
        if recall_base == "all":  # the second oracle: sklearn on (correct, top-1 score)
            correct, score = ref.top1(sims[row["technique"]], gt)
            precision, recall, _ = precision_recall_curve(correct, score)
            assert row["auc_pr"] == pytest.approx(auc(recall, precision), rel=1e-9)
            assert row["pr0"] == pytest.approx(precision[-2])
