"""Matrix, ground-truth and descriptor readers (no lake involved)."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest
import scipy.io

from vpr_analytics.errors import VprError
from vpr_analytics.ingest.readers import (
    read_descriptors,
    read_ground_truth,
    read_matrix,
    to_similarity,
    vprbench_ground_truth,
)

M = np.array([[0.5, 0.25, 1.0], [2.0, -1.0, 0.0]])  # 2 queries x 3 refs


def test_npy_and_npz(tmp_path):
    np.save(tmp_path / "m.npy", M)
    np.savez(tmp_path / "one.npz", scores=M)
    np.savez(tmp_path / "two.npz", a=M, b=M * 2)
    np.testing.assert_array_equal(read_matrix(tmp_path / "m.npy"), M)
    np.testing.assert_array_equal(read_matrix(tmp_path / "one.npz"), M)
    np.testing.assert_array_equal(read_matrix(tmp_path / "two.npz", key="b"), M * 2)
    with pytest.raises(VprError, match=r"two\.npz: holds several arrays \(a, b\); choose one with --key"):
        read_matrix(tmp_path / "two.npz")
    with pytest.raises(VprError, match="no array named 'c'; it holds: a, b"):
        read_matrix(tmp_path / "two.npz", key="c")


@pytest.mark.parametrize("text", [
    "0.5,0.25,1\n2,-1,0\n",            # no header
    "r0,r1,r2\n0.5,0.25,1\n2,-1,0\n",  # header detected (not numbers)
    "0.5\t0.25\t1\n2\t-1\t0\n",        # tab separated
    "0.5 0.25 1\n2 -1 0\n",            # whitespace separated
])
def test_csv_matrix(tmp_path, text):
    (tmp_path / "m.csv").write_text(text)
    np.testing.assert_array_equal(read_matrix(tmp_path / "m.csv"), M)


def test_csv_not_numeric(tmp_path):
    (tmp_path / "m.csv").write_text("1,2\nx,3\n")
    with pytest.raises(VprError, match=r"m\.csv: not a numeric CSV table"):
        read_matrix(tmp_path / "m.csv")


def test_parquet_wide_and_long(tmp_path):
    pl.DataFrame({f"r{j}": M[:, j] for j in range(3)}).write_parquet(tmp_path / "wide.parquet")
    np.testing.assert_array_equal(read_matrix(tmp_path / "wide.parquet"), M)
    q, r = np.meshgrid(np.arange(2), np.arange(3), indexing="ij")
    long = pl.DataFrame({"query_id": q.ravel(), "ref_id": r.ravel(), "similarity": M.ravel()})
    long.sample(fraction=1.0, shuffle=True, seed=1).write_parquet(tmp_path / "long.parquet")
    np.testing.assert_array_equal(read_matrix(tmp_path / "long.parquet"), M)
    long.head(5).write_parquet(tmp_path / "holes.parquet")
    with pytest.raises(VprError, match=r"every \(query_id, ref_id\) pair of 2 x 3 exactly once, got 5 rows"):
        read_matrix(tmp_path / "holes.parquet")
    pl.DataFrame({"a": [1.0], "name": ["x"]}).write_parquet(tmp_path / "text.parquet")
    with pytest.raises(VprError, match="column 'name' is large_string, not numeric"):
        read_matrix(tmp_path / "text.parquet")


def test_matrix_shape_and_type_errors(tmp_path):
    np.save(tmp_path / "v.npy", np.arange(3.0))
    np.save(tmp_path / "e.npy", np.zeros((0, 4)))
    np.save(tmp_path / "b.npy", np.ones((2, 2), dtype=bool))
    (tmp_path / "m.txt").write_text("1")
    with pytest.raises(VprError, match=r"v\.npy: the score matrix must be a 2-D array, got shape \(3,\)"):
        read_matrix(tmp_path / "v.npy")
    with pytest.raises(VprError, match=r"e\.npy: the score matrix is empty"):
        read_matrix(tmp_path / "e.npy")
    with pytest.raises(VprError, match="must hold real numbers, got dtype bool"):
        read_matrix(tmp_path / "b.npy")
    with pytest.raises(VprError, match=r"cannot read score matrix from a \.txt file"):
        read_matrix(tmp_path / "m.txt")
    with pytest.raises(VprError, match="no such file"):
        read_matrix(tmp_path / "none.npy")


def test_distance_negated():
    sim, what = to_similarity(M, distance=True)
    np.testing.assert_array_equal(sim, -M)
    assert what == "distance negated"
    assert to_similarity(M, distance=False) == (M, "")


def test_vprbench_gt():
    a = np.empty((3, 2), dtype=object)
    a[:, 0] = [0, 1, 2]
    a[:, 1] = [[0, 1], np.array([2]), []]  # lists, arrays and an empty GT row
    gt = vprbench_ground_truth(a, 4, "gt.npy")
    assert gt.lists() == [[0, 1], [2], []]
    a[2, 1] = [4]
    with pytest.raises(VprError, match="ref id 4 is out of range 0..3"):
        vprbench_ground_truth(a, 4, "gt.npy")


GT_QR = np.array([[1, 0, 0], [0, 1, 1]], dtype=bool)  # query 0 -> {0}; query 1 -> {1, 2}


def test_boolean_gt_layouts(tmp_path):
    np.save(tmp_path / "qr.npy", GT_QR)
    np.save(tmp_path / "rq.npy", GT_QR.T)
    np.savez(tmp_path / "tutorial.npz", GThard=GT_QR.T, GTsoft=GT_QR.T | True)
    # stated layouts; a VPR_Tutorial file (GThard) is refs x queries by its format unless stated otherwise
    for name, layout in (("qr.npy", None), ("qr.npy", "qr"), ("rq.npy", "rq"), ("tutorial.npz", None),
                         ("tutorial.npz", "rq")):
        gt = read_ground_truth(tmp_path / name, 2, 3, layout=layout)
        assert gt.lists() == [[0], [1, 2]], (name, layout)
    gt = read_ground_truth(tmp_path / "tutorial.npz", 2, 3, key="GTsoft")
    assert gt.lists() == [[0, 1, 2], [0, 1, 2]]
    # a plain matrix follows the score matrix's layout
    assert read_ground_truth(tmp_path / "rq.npy", 2, 3, scores_layout="rq").lists() == [[0], [1, 2]]
    with pytest.raises(VprError, match=r"qr\.npy: GT matrix is 2 x 3 but the scores \(--layout qr\) are 2 queries x 3 "
                                       r"refs, so as --gt-layout rq \(refs x queries\) the GT should be 3 x 2: it "
                                       r"fits only transposed"):
        read_ground_truth(tmp_path / "qr.npy", 2, 3, layout="rq")
    # R x Q given as qr: refused with both shapes and both flags, never transposed silently
    with pytest.raises(VprError, match=r"rq\.npy: GT matrix is 3 x 2 .* fits only transposed.*--layout qr\|rq "
                                       r"for the score matrix, --gt-layout qr\|rq for the GT"):
        read_ground_truth(tmp_path / "rq.npy", 2, 3)
    with pytest.raises(VprError, match="--gt-layout auto is no longer accepted"):
        read_ground_truth(tmp_path / "rq.npy", 2, 3, layout="auto")


def test_square_gt_takes_the_stated_layout(tmp_path):
    # 2 x 2: qr (the default for a plain matrix) reads rows as queries; rq transposes
    np.save(tmp_path / "sq.npy", np.array([[0, 1], [0, 0]], dtype=np.uint8))
    notes: list[str] = []
    assert read_ground_truth(tmp_path / "sq.npy", 2, 2, notes=notes).lists() == [[1], []]
    assert notes == []
    assert read_ground_truth(tmp_path / "sq.npy", 2, 2, layout="rq").lists() == [[], [0]]
    np.save(tmp_path / "two.npy", np.array([[0, 2], [0, 0]]))
    with pytest.raises(VprError, match="only 0/1 or True/False"):
        read_ground_truth(tmp_path / "two.npy", 2, 2)


@pytest.mark.parametrize("text", ["0,0\n1,1\n1,2\n", "query_id,ref_id\n0,0\n1,1\n1,2\n", "ref_id,query_id\n0,0\n1,1\n2,1\n"])
def test_pairs_csv(tmp_path, text):
    (tmp_path / "gt.csv").write_text(text)
    assert read_ground_truth(tmp_path / "gt.csv", 2, 3).lists() == [[0], [1, 2]]


def test_pairs_csv_out_of_range(tmp_path):
    (tmp_path / "gt.csv").write_text("0,0\n5,1\n")
    with pytest.raises(VprError, match=r"gt\.csv: line 2: query id 5 is out of range 0..1"):
        read_ground_truth(tmp_path / "gt.csv", 2, 3)


def test_descriptors_npy_npz_mat(tmp_path):
    d = np.arange(12, dtype=np.float32).reshape(4, 3)
    np.save(tmp_path / "d.npy", d)
    np.savez(tmp_path / "d.npz", feats=d)
    scipy.io.savemat(tmp_path / "d.mat", {"feats": d, "other": d[:2]})
    np.testing.assert_array_equal(read_descriptors(tmp_path / "d.npy"), d)
    np.testing.assert_array_equal(read_descriptors(tmp_path / "d.npz"), d)
    np.testing.assert_array_equal(read_descriptors(tmp_path / "d.mat", key="feats"), d)
    with pytest.raises(VprError, match="holds several arrays"):
        read_descriptors(tmp_path / "d.mat")
    np.save(tmp_path / "nan.npy", np.array([[1.0, np.nan]]))
    with pytest.raises(VprError, match=r"nan\.npy: 1 NaN or infinite value\(s\) in the descriptors, first at \(0, 1\)"):
        read_descriptors(tmp_path / "nan.npy")


def test_mat_v73_needs_h5py(tmp_path, monkeypatch):
    # a MATLAB v7.3 file starts with a 128-byte header whose version field is 0x0200 (HDF5 follows)
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."
    header = header.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02" + b"IM"
    (tmp_path / "v73.mat").write_bytes(header + b"\x00" * 512)
    monkeypatch.setitem(__import__("sys").modules, "h5py", None)  # as if h5py were not installed
    with pytest.raises(VprError, match=r"v73\.mat: is a MATLAB v7\.3 \(HDF5\) file, which needs h5py"):
        read_descriptors(tmp_path / "v73.mat")
