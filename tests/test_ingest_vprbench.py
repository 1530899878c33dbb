"""VPR-Bench tree ingest: a small synthetic tree, then the real SPEDTEST and Corridor data."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
from conftest import VPRBENCH, require_shared
from numpy.lib import format as npformat
from reference.outcomes import outcomes_reference

from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError
from vpr_analytics.ingest.safe_pickle import load_npy
from vpr_analytics.ingest.vprbench import ingest_vprbench
from vpr_analytics.lake import Lake

REAL = {"SPEDTEST": 607, "corridor": 111}
REAL_TECHNIQUES = ["alexnet_vpr", "amosnet", "ap-gem-r101", "calc", "cohog", "densevlad", "hog", "hybridnet",
                   "netvlad", "regionvlad"]


def save_py2_style(path: Path, array: np.ndarray) -> None:
    """An object array written as Python 2's numpy did: .npy header, then a protocol-2 pickle."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        npformat.write_array_header_1_0(fh, {"descr": "|O", "fortran_order": False, "shape": array.shape})
        pickle.dump(array, fh, protocol=2)


def precomputed(sim: np.ndarray, top1: np.ndarray | None = None) -> np.ndarray:
    top1 = np.argmax(sim, axis=1) if top1 is None else top1
    out = np.empty(6, dtype=object)
    out[:] = [np.arange(sim.shape[0]), top1, sim.max(axis=1), sim, 0.5, 0.001]
    return out


def gt_array(lists: list[list[int]]) -> np.ndarray:
    a = np.empty((len(lists), 2), dtype=object)
    for i, refs in enumerate(lists):
        a[i, 0], a[i, 1] = i, list(refs)
    return a


# Toy_Set: 3 queries x 4 refs. TechA: argmax (3, 0, 1), GT {3}, {1}, {1, 2} -> correct T, F, T.
TECH_A = np.array([[0.1, 0.2, 0.3, 0.9], [0.8, 0.7, 0.0, 0.0], [0.0, 0.5, 0.5, 0.1]])
# Tech-B: the file's stored top-1 of query 1 is 2 although the argmax is 1 (one disagreement)
TECH_B = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.6, 0.4, 0.0], [0.2, 0.2, 0.2, 0.2]])
TOY_GT = [[3], [1], [1, 2]]


def write_vprbench_tree(root: Path) -> Path:
    save_py2_style(root / "datasets" / "Toy_Set" / "ground_truth_new.npy", gt_array(TOY_GT))
    matches = root / "precomputed_matches" / "Toy_Set"
    save_py2_style(matches / "TechA" / "precomputed_data_corrected.npy", precomputed(TECH_A))
    save_py2_style(matches / "Tech-B" / "precomputed_data_corrected.npy", precomputed(TECH_B, np.array([0, 2, 0])))
    (matches / "notes_only").mkdir()  # a folder without a matrix is not a technique
    return root


def outcomes(lake: Lake, dataset: str):
    with Engine(lake.root) as eng:
        return eng.query("SELECT * FROM outcomes WHERE dataset = $d ORDER BY technique, query_id", {"d": dataset})


def test_synthetic_tree(tmp_path):
    root = write_vprbench_tree(tmp_path / "vb")
    lake = Lake(tmp_path / "lake")
    rep = ingest_vprbench(lake, root, "TOY_SET")  # found by slug: toy_set
    assert (rep.dataset, rep.n_queries, rep.n_refs) == ("toy_set", 3, 4)
    assert rep.techniques == ["tech-b", "techa"]
    assert rep.notes == ["tech-b: stored top-1 ids disagree with the matrix argmax on 1 of 3 queries "
                         "(outcomes follow the matrix)"]
    got = outcomes(lake, "toy_set")
    a = got.filter(technique="techa")
    assert a["top1_ref_id"].to_list() == [3, 0, 1]  # query 2: 0.5 at refs 1 and 2 -> lowest id
    assert a["correct"].to_list() == [True, False, True]
    with Engine(lake.root) as eng:
        tech = eng.query("SELECT * FROM techniques ORDER BY technique")
    assert tech["descriptor"].to_list() == ["VPR-Bench precomputed matches (precomputed_data_corrected.npy)"] * 2
    assert tech["source"][1].endswith("TechA/precomputed_data_corrected.npy")
    assert tech["encode_seconds"].to_list() == [0.5, 0.5]


def test_one_technique_added_to_existing_dataset(tmp_path):
    root = write_vprbench_tree(tmp_path / "vb")
    lake = Lake(tmp_path / "lake")
    ingest_vprbench(lake, root, "toy_set", ["techa"])
    rep = ingest_vprbench(lake, root, "toy_set", ["Tech-B"])
    assert rep.techniques == ["tech-b"]
    assert lake.partition_values("scores", "technique", dataset="toy_set") == ["tech-b", "techa"]


def test_unknown_dataset_and_technique(tmp_path):
    root = write_vprbench_tree(tmp_path / "vb")
    lake = Lake(tmp_path / "lake")
    with pytest.raises(VprError, match="unknown dataset 'nowhere' under .*precomputed_matches; it has: Toy_Set"):
        ingest_vprbench(lake, root, "nowhere")
    with pytest.raises(VprError, match="unknown technique 'hog' under .*Toy_Set; it has: tech-b, techa"):
        ingest_vprbench(lake, root, "toy_set", ["hog"])
    assert not lake.root.exists()


# --- the real data ----------------------------------------------------------------------------

def real_file(dataset: str, folder: str) -> Path:
    return VPRBENCH / "precomputed_matches" / dataset / folder / "precomputed_data_corrected.npy"


def real_gt_matrix(dataset: str) -> np.ndarray:
    """GT as a boolean Q x R matrix, built here from the file independently of the ingest code."""
    raw = load_npy(VPRBENCH / "datasets" / dataset / "ground_truth_new.npy")
    n = REAL[dataset]
    gt = np.zeros((n, n), dtype=bool)
    for qid, refs in raw:
        gt[int(qid), [int(r) for r in np.atleast_1d(refs)]] = True
    return gt


@pytest.mark.slow
@pytest.mark.parametrize("dataset", list(REAL))
def test_real_outcomes_agree_with_stored_top1(real_lake, dataset):
    require_shared(VPRBENCH)
    slug = dataset.lower()
    folders = {p.name.lower(): p.name for p in (VPRBENCH / "precomputed_matches" / dataset).iterdir()}
    assert real_lake.partition_values("techniques", "technique", dataset=slug) == REAL_TECHNIQUES
    got_all = outcomes(real_lake, slug)
    gt = real_gt_matrix(dataset)
    for tech in REAL_TECHNIQUES:
        raw = load_npy(real_file(dataset, folders[tech]))
        sim = np.asarray(raw[3], dtype=np.float32)
        stored = np.asarray(raw[1]).astype(np.int64)
        argmax = np.argmax(sim, axis=1)  # first maximum = lowest ref id on ties
        got = got_all.filter(technique=tech)
        assert got.height == REAL[dataset] == sim.shape[0] == sim.shape[1]
        top1 = got["top1_ref_id"].to_numpy()
        agree = stored == argmax
        np.testing.assert_array_equal(top1[agree], stored[agree], err_msg=tech)
        np.testing.assert_array_equal(top1, argmax, err_msg=tech)
        np.testing.assert_array_equal(got["correct"].to_numpy(), gt[np.arange(sim.shape[0]), argmax], err_msg=tech)
        want = outcomes_reference(sim, gt)
        assert got["first_correct_rank"].to_list() == want["first_correct_rank"], tech
        np.testing.assert_array_equal(got["top1_score"].to_numpy(), sim.max(axis=1), err_msg=tech)


@pytest.mark.slow
def test_real_stored_top1_all_agree_and_no_notes(tmp_path):
    require_shared(VPRBENCH)
    # the VPR-Bench files' stored top-1 ids match the float32 matrix argmax everywhere: no notes
    rep = ingest_vprbench(Lake(tmp_path / "lake"), VPRBENCH, "corridor")
    assert rep.notes == []
    assert rep.rows["scores"] == 10 * 111 * 111
    assert rep.rows["ground_truth"] == int(real_gt_matrix("corridor").sum())


@pytest.mark.slow
def test_real_gt_shapes(real_lake):
    require_shared(VPRBENCH)
    with Engine(real_lake.root) as eng:
        ds = eng.query("SELECT dataset, n_queries, n_refs, gt_kind FROM datasets ORDER BY dataset")
        per_query = eng.query("SELECT count(*) AS n FROM ground_truth WHERE dataset = 'spedtest' GROUP BY query_id")
    assert ds.rows() == [("corridor", 111, 111, "vprbench_npy"), ("spedtest", 607, 607, "vprbench_npy")]
    assert per_query["n"].to_list() == [1] * 607  # SPEDTest accepts exactly one ref per query
