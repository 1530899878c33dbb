"""VPR_Tutorial files: GThard / GTsoft (R x Q) in .npz and .mat (struct or variables, v5 and v7.3),
S as refs x queries, --gt-soft mask, `vpr ingest tutorial`, and refusals of ambiguous orientation."""

from __future__ import annotations

import builtins
import json
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from mat_files import save_v5, save_v73

from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError
from vpr_analytics.ingest.readers import read_ground_truth, read_matrix
from vpr_analytics.ingest.tutorial import mask_soft

# VPR_Tutorial layout: rows are the 4 references, columns the 3 queries
S_RQ = np.array([[0.9, 0.1, 0.2],
                 [0.8, 0.7, 0.1],
                 [0.1, 0.6, 0.3],
                 [0.0, 0.2, 0.4]])
GT_HARD = np.array([[1, 0, 0],   # query 0 -> ref 0, query 1 -> ref 2, query 2 -> ref 3
                    [0, 0, 0],
                    [0, 1, 0],
                    [0, 0, 1]], dtype=bool)
GT_SOFT = GT_HARD.copy()
GT_SOFT[1, 0] = GT_SOFT[1, 1] = True  # ref 1 is "don't care" for queries 0 and 1


def run(lake, *args):
    return CliRunner().invoke(cli, ["--lake", str(lake), *[str(a) for a in args]])


def outcomes(lake, dataset="gp"):
    with Engine(lake) as eng:
        return eng.query("SELECT technique, query_id, top1_ref_id, CAST(top1_score AS DOUBLE) AS s, correct "
                         "FROM outcomes WHERE dataset = $d ORDER BY technique, query_id", {"d": dataset})


def test_mat_struct_gt_v5_and_v73_and_npz_read_alike(tmp_path):
    files = [save_v5(tmp_path / "gt5.mat", {"GT": {"GThard": GT_HARD, "GTsoft": GT_SOFT}}),
             save_v73(tmp_path / "gt73.mat", {"GT": {"GThard": GT_HARD, "GTsoft": GT_SOFT}}),
             save_v5(tmp_path / "vars.mat", {"GThard": GT_HARD, "GTsoft": GT_SOFT})]
    np.savez(tmp_path / "GT.npz", GThard=GT_HARD, GTsoft=GT_SOFT)
    files.append(tmp_path / "GT.npz")
    for path in files:
        # R x Q by the format: read as rq without being told; 3 queries x 4 refs
        assert read_ground_truth(path, 3, 4).lists() == [[0], [2], [3]], path.name
        assert read_ground_truth(path, 3, 4, key="GTsoft").lists() == [[0, 1], [1, 2], [3]], path.name
    assert read_ground_truth(tmp_path / "gt5.mat", 3, 4, key="GT.GTsoft").lists() == [[0, 1], [1, 2], [3]]


def test_v73_without_h5py_is_a_clear_error(tmp_path, monkeypatch):
    path = save_v73(tmp_path / "gt.mat", {"GT": {"GThard": GT_HARD, "GTsoft": GT_SOFT}})
    real_import = builtins.__import__

    def no_h5py(name, *args, **kwargs):  # type: ignore[no-untyped-def]
        if name == "h5py":
            raise ImportError("No module named 'h5py'")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "h5py", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_h5py)
    with pytest.raises(VprError, match=r"gt\.mat: is a MATLAB v7\.3 \(HDF5\) file, which needs h5py"):
        read_ground_truth(path, 3, 4)


def test_mat_score_matrix_with_key_and_distance(tmp_path):
    # a SeqSLAM-like difference matrix D (Q x R, smaller is better) saved by MATLAB next to another variable
    d = np.array([[0.1, 0.5, 0.9], [0.7, 0.2, 0.3]])
    save_v5(tmp_path / "D.mat", {"D": d, "params": np.array([[10.0]])})
    with pytest.raises(VprError, match=r"holds several arrays \(D, params\); choose one with --key"):
        read_matrix(tmp_path / "D.mat")
    assert np.array_equal(read_matrix(tmp_path / "D.mat", "D"), d)
    res = run(tmp_path / "lake", "ingest", "matrix", tmp_path / "D.mat", "-d", "seq", "-t", "seqslam", "--key", "D",
              "--distance", "--gt-tolerance", "0")
    assert res.exit_code == 0, res.output
    got = outcomes(tmp_path / "lake", "seq")
    # argmin per query: q0 -> ref 0 (0.1), q1 -> ref 1 (0.2); both on the diagonal: correct
    assert got["top1_ref_id"].to_list() == [0, 1] and got["correct"].to_list() == [True, True]
    assert got["s"].to_list() == pytest.approx([-0.1, -0.2])
    save_v5(tmp_path / "one.mat", {"D": d})
    assert np.array_equal(read_matrix(tmp_path / "one.mat"), d)  # the single variable by default


def test_ingest_tutorial_folder_hard_and_soft_mask(tmp_path):
    folder = tmp_path / "GardensPoint"
    folder.mkdir()
    save_v5(folder / "gt.mat", {"GT": {"GThard": GT_HARD, "GTsoft": GT_SOFT}})
    np.save(folder / "S_hdc.npy", S_RQ)
    np.save(folder / "S_sad.npy", -S_RQ)  # the worst ref becomes the best
    res = run(tmp_path / "lake", "ingest", "tutorial", folder, "-d", "gp")
    assert res.exit_code == 0, res.output
    assert "ingested dataset gp: 3 queries x 4 refs, 2 technique(s): hdc, sad" in res.output
    got = outcomes(tmp_path / "lake").filter(technique="hdc")
    # columns of S are queries: q0 -> ref 0 (0.9, in GThard), q1 -> ref 1 (0.7; GThard says ref 2), q2 -> ref 3
    assert got["top1_ref_id"].to_list() == [0, 1, 3]
    assert got["correct"].to_list() == [True, False, True]

    res = run(tmp_path / "lake2", "ingest", "tutorial", folder, "-d", "gp", "--gt-soft", "mask")
    assert res.exit_code == 0, res.output
    got = outcomes(tmp_path / "lake2").filter(technique="hdc")
    # GTsoft-only pairs (ref 1, q0) and (ref 1, q1) become min(S) = 0.0: q1's best is now ref 2 (0.6), correct
    assert got["top1_ref_id"].to_list() == [0, 2, 3]
    assert got["correct"].to_list() == [True, True, True]
    with Engine(tmp_path / "lake2") as eng:
        masked = eng.query("SELECT technique, query_id, CAST(similarity AS DOUBLE) AS s FROM scores "
                           "WHERE ref_id = 1 ORDER BY technique, query_id").rows()
        tech = eng.query("SELECT technique, soft_masked, params FROM techniques ORDER BY technique").rows()
        ds = eng.query("SELECT gt_variant, gt_tolerance, frame_aligned FROM datasets").rows()
    # hdc: min(S) = 0.0 at the two soft-only pairs, q2's 0.1 untouched; sad (-S): min(-S) = -0.9
    assert masked == [("hdc", 0, 0.0), ("hdc", 1, 0.0), ("hdc", 2, pytest.approx(0.1)),
                      ("sad", 0, pytest.approx(-0.9)), ("sad", 1, pytest.approx(-0.9)), ("sad", 2, pytest.approx(-0.1))]
    assert [t[1] for t in tech] == [True, True]
    assert json.loads(tech[0][2])["soft_masked_pairs"] == 2
    # GThard (q0 -> 0, q1 -> 2, q2 -> 3) is not "same index +- n": no tolerance, not known to be frame-aligned
    assert ds == [("soft_mask", None, None)]


def test_ingest_tutorial_single_npz_and_plain_s(tmp_path):
    np.savez(tmp_path / "run.npz", S=S_RQ, GThard=GT_HARD, GTsoft=GT_SOFT)
    res = run(tmp_path / "lake", "ingest", "tutorial", tmp_path / "run.npz", "-d", "gp")
    assert res.exit_code == 1 and "name its technique with --technique" in str(res.exception)
    res = run(tmp_path / "lake", "ingest", "tutorial", tmp_path / "run.npz", "-d", "gp", "-t", "HDC-DELF")
    assert res.exit_code == 0, res.output
    assert outcomes(tmp_path / "lake")["correct"].to_list() == [True, False, True]
    folder = tmp_path / "plain"
    folder.mkdir()
    np.savez(folder / "GT.npz", GThard=GT_HARD, GTsoft=GT_SOFT)
    save_v5(folder / "S.mat", {"S": S_RQ})
    res = run(tmp_path / "lake3", "ingest", "tutorial", folder, "-d", "gp", "-t", "netvlad")
    assert res.exit_code == 0, res.output
    assert outcomes(tmp_path / "lake3")["top1_ref_id"].to_list() == [0, 1, 3]


def test_orientation_refusals(tmp_path):
    np.savez(tmp_path / "GT.npz", GThard=GT_HARD, GTsoft=GT_SOFT)
    np.save(tmp_path / "S_rq.npy", S_RQ)
    # R x Q scores given to `ingest matrix` without --layout rq: 4 "queries" x 3 "refs" against a GT of
    # 3 queries x 4 refs; the GT fits only transposed, so it is refused naming both flags
    res = run(tmp_path / "lake", "ingest", "matrix", tmp_path / "S_rq.npy", "-d", "gp", "-t", "t", "--gt",
              tmp_path / "GT.npz")
    assert res.exit_code == 1
    msg = str(res.exception)
    assert "GT matrix is 4 x 3 but the scores (--layout qr) are 4 queries x 3 refs" in msg
    assert "fits only transposed" in msg and "--layout qr|rq" in msg and "--gt-layout qr|rq" in msg
    assert not (tmp_path / "lake").exists()
    res = run(tmp_path / "lake", "ingest", "matrix", tmp_path / "S_rq.npy", "-d", "gp", "-t", "t", "--gt",
              tmp_path / "GT.npz", "--layout", "rq")
    assert res.exit_code == 0, res.output
    assert outcomes(tmp_path / "lake")["correct"].to_list() == [True, False, True]
    # the case: a transposed 60 x 50 score matrix with a correct 50 x 60 (queries x refs) GT
    rng = np.random.default_rng(0)
    np.save(tmp_path / "s60.npy", rng.random((60, 50)))
    np.save(tmp_path / "gt50.npy", rng.random((50, 60)) < 0.1)
    res = run(tmp_path / "lake2", "ingest", "matrix", tmp_path / "s60.npy", "-d", "x", "-t", "t", "--gt",
              tmp_path / "gt50.npy")
    assert res.exit_code == 1 and "fits only transposed" in str(res.exception)
    # a VPR-Bench-style GT (one row per query) with a transposed matrix: refused too
    np.save(tmp_path / "s60x50.npy", rng.random((60, 50)))
    res = run(tmp_path / "lake2", "ingest", "matrix", tmp_path / "s60x50.npy", "-d", "x", "-t", "t",
              "--gt-layout", "auto", "--gt", tmp_path / "gt50.npy")
    assert res.exit_code == 1 and "--gt-layout auto is no longer accepted" in str(res.exception)
    # ingest tutorial told the scores are qr when they are rq
    folder = tmp_path / "tut"
    folder.mkdir()
    np.savez(folder / "GT.npz", GThard=GT_HARD, GTsoft=GT_SOFT)
    np.save(folder / "S_x.npy", S_RQ)
    res = run(tmp_path / "lake3", "ingest", "tutorial", folder, "-d", "gp", "--layout", "qr")
    assert res.exit_code == 1 and "fits only transposed" in str(res.exception)


def test_tutorial_errors(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    np.save(empty / "S.npy", S_RQ)
    res = run(tmp_path / "lake", "ingest", "tutorial", empty, "-d", "gp", "-t", "x")
    assert res.exit_code == 1 and "no ground truth: expected an .npz or .mat file holding GThard" in str(res.exception)
    nos = tmp_path / "nos"
    nos.mkdir()
    np.savez(nos / "GT.npz", GThard=GT_HARD)
    res = run(tmp_path / "lake", "ingest", "tutorial", nos, "-d", "gp")
    assert res.exit_code == 1 and "no score matrix: expected S.npy" in str(res.exception)
    np.save(nos / "S.npy", S_RQ)
    res = run(tmp_path / "lake", "ingest", "tutorial", nos, "-d", "gp", "-t", "x", "--gt-soft", "mask")
    assert res.exit_code == 1 and "--gt-soft mask needs GTsoft" in str(res.exception)
    res = run(tmp_path / "lake", "ingest", "matrix", nos / "S.npy", "-d", "gp", "-t", "x", "--gt-tolerance", "0",
              "--gt-soft", "mask")
    assert res.exit_code == 1 and "--gt-soft mask needs --gt FILE" in str(res.exception)
    assert not (tmp_path / "lake").exists()


def test_soft_mask_variants_do_not_mix(tmp_path):
    folder = tmp_path / "gp"
    folder.mkdir()
    np.savez(folder / "GT.npz", GThard=GT_HARD, GTsoft=GT_SOFT)
    np.save(folder / "S_a.npy", S_RQ)
    assert run(tmp_path / "lake", "ingest", "tutorial", folder, "-d", "gp", "--gt-soft", "mask").exit_code == 0
    np.save(tmp_path / "b.npy", S_RQ)
    res = run(tmp_path / "lake", "ingest", "matrix", tmp_path / "b.npy", "-d", "gp", "-t", "b", "--layout", "rq",
              "--gt", folder / "GT.npz")
    assert res.exit_code == 1 and "was ingested with GT variant soft_mask" in str(res.exception)
    res = run(tmp_path / "lake", "ingest", "matrix", tmp_path / "b.npy", "-d", "gp", "-t", "b", "--layout", "rq",
              "--gt", folder / "GT.npz", "--gt-soft", "mask")
    assert res.exit_code == 0, res.output


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 6), st.integers(2, 6), st.integers(0, 2**31 - 1))
def test_soft_mask_matches_the_tutorial_reference(n_refs, n_queries, seed):
    # VPR_Tutorial's evaluation: S = S_in.copy(); S[GTsoft & ~GThard] = S_in.min()
    rng = np.random.default_rng(seed)
    s = rng.normal(size=(n_queries, n_refs))
    hard = rng.random((n_queries, n_refs)) < 0.3
    soft = hard | (rng.random((n_queries, n_refs)) < 0.3)
    original = s.copy()
    expected = s.copy()
    expected[soft & ~hard] = s.min()
    got, n = mask_soft(s, soft & ~hard)
    assert np.array_equal(got, expected) and n == int((soft & ~hard).sum())
    assert np.array_equal(s, original)  # the input is not modified


def test_sparse_logical_gt_in_a_mat_file(tmp_path):
    import scipy.sparse

    # MATLAB's GThard = sparse(logical(...)): read densely
    save_v5(tmp_path / "gt.mat", {"GThard": scipy.sparse.csc_matrix(GT_HARD.astype(np.float64))})
    assert read_ground_truth(tmp_path / "gt.mat", 3, 4).lists() == [[0], [2], [3]]
