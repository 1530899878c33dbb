"""Complementarity, oracle and McNemar on the real SPEDTEST and Corridor data (../shared), checked
against counts computed here straight from the VPR-Bench matrices (argmax + GT)."""

from __future__ import annotations

import functools
import math

import numpy as np
import polars as pl
import pytest
from click.testing import CliRunner
from conftest import VPRBENCH
from reference import complementarity as ref

from vpr_analytics.analytics import complementarity as comp
from vpr_analytics.analytics import oracle
from vpr_analytics.analytics.significance import mcnemar_pairs, technique_outcomes
from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine

pytestmark = pytest.mark.slow
FOLDERS = {"spedtest": "SPEDTEST", "corridor": "corridor"}
TECHNIQUES = ["alexnet_vpr", "amosnet", "ap-gem-r101", "calc", "cohog", "densevlad", "hog", "hybridnet",
              "netvlad", "regionvlad"]
FOLDER_OF = {"alexnet_vpr": "AlexNet_VPR", "amosnet": "AMOSNet", "calc": "CALC", "cohog": "CoHOG", "hog": "HOG",
             "hybridnet": "HybridNet", "netvlad": "NetVLAD", "regionvlad": "RegionVLAD",
             "ap-gem-r101": "ap-gem-r101", "densevlad": "denseVLAD"}


@functools.cache
def raw(dataset: str) -> tuple[np.ndarray, np.ndarray]:
    """(correct Q x 10, matches Q x 10) from the .npy files, columns in TECHNIQUES order."""
    from vpr_analytics.ingest.safe_pickle import load_npy

    folder = FOLDERS[dataset]
    gt_raw = load_npy(VPRBENCH / "datasets" / folder / "ground_truth_new.npy")
    gt = [set(np.atleast_1d(np.asarray(row[1])).astype(int).tolist()) for row in gt_raw]
    cols_c, cols_m = [], []
    for t in TECHNIQUES:
        data = load_npy(VPRBENCH / "precomputed_matches" / folder / FOLDER_OF[t] / "precomputed_data_corrected.npy")
        sim = np.asarray(data[3], dtype=np.float64).astype(np.float32)  # the lake stores float32
        m = np.argmax(sim, axis=1)  # ties: lowest ref id
        cols_m.append(m)
        cols_c.append(np.array([int(m[q]) in gt[q] for q in range(len(gt))]))
    return np.column_stack(cols_c), np.column_stack(cols_m)


@pytest.fixture(scope="module")
def engine(real_lake):
    with Engine(real_lake.root) as eng:
        yield eng


@pytest.mark.parametrize("dataset", ["spedtest", "corridor"])
def test_every_pair_against_raw_counts(engine, dataset):
    correct, matches = raw(dataset)
    table = comp.pair_table(engine, dataset)
    assert table.height == 90
    want = ref.all_pairs(correct, matches, TECHNIQUES)
    for row in table.iter_rows(named=True):
        w = want[(row["primary"], row["secondary"])]
        for key in ("both_correct", "primary_only", "secondary_only", "both_wrong", "n_queries"):
            assert row[key] == w[key], (dataset, row["primary"], row["secondary"], key)
        for key in ("complementarity", "mape", "jaccard_overlap"):
            assert row[key] == pytest.approx(w[key]) or (math.isnan(row[key]) and math.isnan(w[key]))


def test_a_few_pairs_by_hand_counts(engine):
    # independently of the reference module: plain boolean algebra on two raw columns
    for dataset, a, b in (("spedtest", "netvlad", "hog"), ("corridor", "cohog", "netvlad"),
                          ("corridor", "amosnet", "calc")):
        correct, _ = raw(dataset)
        ca, cb = correct[:, TECHNIQUES.index(a)], correct[:, TECHNIQUES.index(b)]
        t = int((~ca & cb).sum())
        f = int((~ca & ~cb).sum())
        row = comp.pair_table(engine, dataset, [a, b]).filter(pl.col("primary") == a).row(0, named=True)
        assert (row["secondary_only"], row["both_wrong"]) == (t, f)
        assert row["complementarity"] == pytest.approx(t / (t + f))
        assert row["mape"] == pytest.approx((ca | cb).mean())


def test_bounds_over_both_datasets(engine):
    result = comp.bounds(engine, ["spedtest", "corridor"])
    assert result.table.height == 90 and not result.missing
    s = {(r["primary"], r["secondary"]): r["complementarity"] for r in comp.pair_table(engine, "spedtest").iter_rows(named=True)}
    c = {(r["primary"], r["secondary"]): r["complementarity"] for r in comp.pair_table(engine, "corridor").iter_rows(named=True)}
    for r in result.table.iter_rows(named=True):
        key = (r["primary"], r["secondary"])
        lo, med, hi = ref.bounds([s[key], c[key]])
        assert (r["lower"], r["median"], r["upper"]) == pytest.approx((lo, med, hi), nan_ok=True)
        assert r["n_datasets"] == 2


@pytest.mark.parametrize("dataset", ["spedtest", "corridor"])
def test_mcnemar_against_raw(engine, dataset):
    correct, _ = raw(dataset)
    table = mcnemar_pairs(engine, technique_outcomes(engine, dataset))
    assert table.height == 45  # each pair once, the better first
    p_values = []
    for r in table.iter_rows(named=True):
        i, j = TECHNIQUES.index(r["first"]), TECHNIQUES.index(r["second"])
        want = ref.mcnemar(correct[:, i], correct[:, j])
        same = ("n_first_only", "n_second_only", "z", "p_value", "z_significant")
        assert {k: r[k] for k in same} == pytest.approx({k: want[k] for k in same})
        assert r["n_first_only"] >= r["n_second_only"]
        p_values.append(want["p_value"])
    assert table["p_holm"].to_list() == pytest.approx(ref.holm(p_values))
    assert table["significant"].to_list() == [p < 0.05 for p in ref.holm(p_values)]


@pytest.mark.parametrize("dataset", ["spedtest", "corridor"])
@pytest.mark.parametrize("k", [2, 3])
def test_oracle_against_brute_force(engine, dataset, k):
    correct, _ = raw(dataset)
    best, best_sets = ref.best_oracle(correct, k)
    table = oracle.oracle_subsets(engine, dataset, k, top=3)
    row = table.row(0, named=True)
    assert row["method"] == "exhaustive"
    assert row["oracle_accuracy"] == pytest.approx(best)
    assert tuple(sorted(TECHNIQUES.index(t) for t in row["techniques"])) in best_sets


def test_cli_on_real_lake(real_lake):
    runner = CliRunner()
    for dataset in ("spedtest", "corridor"):
        for args, n_rows in ((["complementarity"], 90), (["mcnemar"], 45)):
            res = runner.invoke(cli, ["--lake", str(real_lake.root), *args, "--dataset", dataset, "--format", "csv",
                                      "--no-save"])
            assert res.exit_code == 0, res.output
            assert len(res.stdout.strip().splitlines()) == 1 + n_rows
    res = runner.invoke(cli, ["--lake", str(real_lake.root), "complementarity", "bounds", "-d", "spedtest",
                              "-d", "corridor", "--format", "csv"])
    assert res.exit_code == 0 and len(res.stdout.strip().splitlines()) == 91
