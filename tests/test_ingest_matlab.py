""".mat files through the one bounded reader (ingest/matlab.py): what scipy.io.loadmat reads, variable
by variable and struct field by struct field, without loading what is not asked for."""

from __future__ import annotations

import struct

import numpy as np
import pytest
import scipy.io
import scipy.sparse
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mat_files import HEADER_V5 as HEADER
from mat_files import compressed, element, logical_matrix, matrix, save_v5, save_v73, struct_of

from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError
from vpr_analytics.ingest.matlab import load_mat
from vpr_analytics.ingest.readers import read_descriptors, read_ground_truth, read_matrix

GT_HARD = np.array([[1, 0, 0], [0, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=bool)  # R x Q: 4 refs, 3 queries
S_RQ = np.array([[0.9, 0.1, 0.2], [0.8, 0.7, 0.1], [0.1, 0.6, 0.3], [0.0, 0.2, 0.4]])


# --- reading what scipy reads ----------------------------------------------------------------------

def scipy_arrays(path) -> dict[str, np.ndarray]:
    """The reference: scipy.io.loadmat of the whole file, 1 x 1 structs flattened to A.B names."""
    out: dict[str, np.ndarray] = {}

    def collect(name, value):
        if hasattr(value, "toarray"):
            value = value.toarray()
        if isinstance(value, np.ndarray) and value.dtype.names:
            if value.size == 1:
                record = value.reshape(-1)[0]
                for f in value.dtype.names:
                    collect(f"{name}.{f}", record[f])
            return
        out[name] = np.asarray(value)

    for name, value in scipy.io.loadmat(path).items():
        if not name.startswith("__"):
            collect(name, value)
    return out


arrays = st.one_of(
    st.tuples(st.integers(1, 5), st.integers(1, 5), st.sampled_from(["f8", "f4", "i4", "u1", "bool"])).map(
        lambda t: np.arange(t[0] * t[1]).reshape(t[0], t[1]).astype(t[2]) % 7),
    st.tuples(st.integers(1, 6), st.integers(1, 6)).map(
        lambda t: scipy.sparse.csc_matrix(np.eye(t[0], t[1]) * 3.0)),
)
names = st.from_regex(r"[A-Za-z][A-Za-z0-9_]{0,6}", fullmatch=True)
variables = st.recursive(arrays, lambda inner: st.dictionaries(names, inner, min_size=1, max_size=3), max_leaves=6)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.dictionaries(names, variables, min_size=1, max_size=4), st.booleans())
def test_every_variable_and_struct_field_reads_as_scipy_reads_it(tmp_path, content, compress):
    path = tmp_path / "x.mat"
    scipy.io.savemat(path, content, do_compression=compress)
    expected = scipy_arrays(path)
    got = load_mat(path)
    assert sorted(got) == sorted(expected)
    for name, want in expected.items():
        a = got[name]
        assert a.shape == want.shape and np.array_equal(a, want), name


def test_a_struct_field_is_read_without_loading_its_siblings(tmp_path):
    # GT.names declares a 30000 x 30000 cell array (scipy would allocate 7 GB for it when loading the
    # struct); only GT.GThard is handed to scipy, so the GT reads at once
    path = tmp_path / "gt.mat"
    path.write_bytes(HEADER + struct_of(b"GT", {"GThard": logical_matrix(GT_HARD), "names": matrix(1, (30000, 30000), b"")}))
    mat = load_mat(path)
    assert sorted(mat) == ["GT.GThard", "GT.names"]
    assert read_ground_truth(path, 3, 4).lists() == [[0], [2], [3]]  # R x Q by the format, GThard found by name
    with pytest.raises(VprError, match=r"gt\.mat: variable GT\.names is a cell array, not a numeric matrix"):
        mat["GT.names"]


def test_nested_structs_and_compressed_structs(tmp_path):
    path = tmp_path / "deep.mat"
    inner = struct_of(b"", {"GThard": logical_matrix(GT_HARD)})
    path.write_bytes(HEADER + compressed(struct_of(b"run", {"gt": inner, "S": matrix(
        6, (4, 3), b"", element(9, S_RQ.tobytes(order="F")))})))
    mat = load_mat(path)
    assert sorted(mat) == ["run.S", "run.gt.GThard"]
    assert np.array_equal(mat["run.S"], S_RQ)
    assert read_ground_truth(path, 3, 4, key="GThard").lists() == [[0], [2], [3]]  # a field named without its struct


def test_a_compressed_struct_field_beyond_the_ratio_is_refused_while_listing(tmp_path):
    zeros = matrix(6, (2000, 2000), b"", element(9, bytes(2000 * 2000 * 8)))  # 32 MB of zeros, ~1030:1
    path = tmp_path / "gt.mat"
    path.write_bytes(HEADER + compressed(struct_of(b"GT", {"GThard": logical_matrix(GT_HARD), "pad": zeros})))
    with pytest.raises(VprError, match=r"gt\.mat: variable 1 inflates to more than .* above --max-ratio 1000 "):
        read_ground_truth(path, 3, 4)
    assert read_ground_truth(path, 3, 4, max_ratio=5000).lists() == [[0], [2], [3]]  # the limit is --max-ratio


def test_numeric_variable_declaring_more_elements_than_its_bytes(tmp_path):
    path = tmp_path / "d.mat"
    path.write_bytes(HEADER + matrix(6, (100000, 100000), b"d", element(9, bytes(16))))
    with pytest.raises(VprError, match=r"d\.mat: variable d declares 100000 x 100000 = 10000000000 elements but "
                                       r"holds \d+ bytes of data \(corrupt or hostile\)"):
        read_matrix(path)


def test_sparse_matrices_are_made_dense_within_the_ratio(tmp_path):
    save_v5(tmp_path / "ok.mat", {"GThard": scipy.sparse.csc_matrix(GT_HARD)})
    assert read_ground_truth(tmp_path / "ok.mat", 3, 4).lists() == [[0], [2], [3]]
    # 100000 x 100000 with no entries: 400 KB of column pointers, 10 GB once dense
    save_v5(tmp_path / "big.mat", {"GThard": scipy.sparse.csc_matrix((100000, 100000), dtype=bool)})
    with pytest.raises(VprError, match=r"big\.mat: sparse variable GThard is 100000 x 100000: 10000000000 bytes "
                                       r"\(9\.3 GiB\) once dense, from \d+ bytes, above --max-ratio 1000"):
        read_ground_truth(tmp_path / "big.mat", 3, 4)


def test_v73_struct_fields_sparse_and_bounds(tmp_path):
    import h5py

    save_v73(tmp_path / "gt.mat", {"GT": {"GThard": GT_HARD, "GTsoft": GT_HARD}, "S": S_RQ})
    mat = load_mat(tmp_path / "gt.mat")
    assert sorted(mat) == ["GT.GThard", "GT.GTsoft", "S"]
    assert np.array_equal(mat["S"], S_RQ) and mat["GT.GThard"].dtype == bool
    # a sparse logical matrix as MATLAB -v7.3 writes it: a group with data, ir (row indices), jc (column starts)
    path = save_v73(tmp_path / "sparse.mat", {})
    with h5py.File(path, "a") as fh:
        group = fh.create_group("GThard")
        group.attrs["MATLAB_class"] = np.bytes_("logical")
        group.attrs["MATLAB_sparse"] = np.uint64(4)
        rows, cols = np.nonzero(GT_HARD.T)  # column-major order of the R x Q matrix: by query, then ref
        group.create_dataset("ir", data=cols.astype(np.uint64))
        group.create_dataset("jc", data=np.searchsorted(rows, np.arange(4)).astype(np.uint64))
        group.create_dataset("data", data=np.ones(rows.size, np.uint8))
        # a dataset declaring 10 GB that HDF5 never stored (an unwritten dataset costs no bytes on disk)
        empty = fh.create_dataset("huge", shape=(100000, 100000), dtype="u1")
        empty.attrs["MATLAB_class"] = np.bytes_("double")
    assert read_ground_truth(path, 3, 4).lists() == [[0], [2], [3]]
    with pytest.raises(VprError, match=r"sparse\.mat: variable huge is 100000 x 100000: 10000000000 bytes \(9\.3 GiB\) "
                                       r"from 0 stored bytes, above --max-ratio 1000"):
        read_matrix(path, "huge")


def test_unreadable_headers_are_one_error_naming_the_file(tmp_path):
    path = tmp_path / "t.mat"
    path.write_bytes(HEADER + element(14, element(6, struct.pack("<II", 6, 0))[:12]))  # flags cut short
    with pytest.raises(VprError, match=r"t\.mat: variable 1: not a readable MATLAB \.mat variable"):
        read_matrix(path)
    path.write_bytes(b"not a mat file at all")
    with pytest.raises(VprError, match=r"t\.mat: not a readable MATLAB \.mat file"):
        read_descriptors(path)
    path.write_bytes(HEADER + element(15, b"\x78\x9c garbage"))
    with pytest.raises(VprError, match=r"t\.mat: variable 1: not a readable MATLAB \.mat variable \(zlib: "):
        read_matrix(path)


def test_other_classes_are_listed_and_refused_by_name(tmp_path):
    save_v5(tmp_path / "m.mat", {"D": S_RQ, "label": "GardensPoint", "cells": np.array([1, "a"], dtype=object)})
    mat = load_mat(tmp_path / "m.mat")
    assert sorted(mat) == ["D", "cells", "label"]
    with pytest.raises(VprError, match=r"m\.mat: variable label is a char array, not a numeric matrix"):
        read_matrix(tmp_path / "m.mat", "label")
    with pytest.raises(VprError, match=r"holds several arrays \(D, cells, label\); choose one with --key"):
        read_matrix(tmp_path / "m.mat")


# --- the front ends: --max-ratio and --replace on ingest tutorial and ingest vme ---------------------

def run(lake, *args):
    return CliRunner().invoke(cli, ["--lake", str(lake), *[str(a) for a in args]])


def test_ingest_tutorial_takes_max_ratio_and_replace(tmp_path):
    folder = tmp_path / "gp"
    folder.mkdir()
    rng = np.random.default_rng(3)
    # a 200 x 150 GThard of few ones: compressed ~75:1 or more
    hard = np.zeros((200, 150), bool)
    hard[rng.integers(0, 200, 150), np.arange(150)] = True
    scipy.io.savemat(folder / "gt.mat", {"GT": {"GThard": hard, "GTsoft": hard}}, do_compression=True)
    np.save(folder / "S_Net VLAD.npy", rng.random((200, 150)))
    lake = tmp_path / "lake"
    res = run(lake, "ingest", "tutorial", folder, "-d", "gp", "--max-ratio", "2")
    assert res.exit_code == 1 and "gt.mat: variable 1 inflates to more than" in str(res.exception)
    assert "above --max-ratio 2 " in str(res.exception) and not lake.exists()
    assert run(lake, "ingest", "tutorial", folder, "-d", "gp").exit_code == 0
    (folder / "S_Net VLAD.npy").rename(folder / "S_net_vlad.npy")
    res = run(lake, "ingest", "tutorial", folder, "-d", "gp")
    assert res.exit_code == 1 and "technique name 'net_vlad' gives the id net_vlad, which dataset gp holds for " \
                                  "technique 'Net VLAD'" in str(res.exception)
    assert run(lake, "ingest", "tutorial", folder, "-d", "gp", "--replace").exit_code == 0
    res = run(lake, "datasets", "--format", "csv")
    head, row = res.output.strip().splitlines()[:2]
    assert head.startswith("dataset,name,n_queries,n_refs,gt_kind,gt_variant,gt_tolerance,gt_radius,frame_aligned,")
    assert row.startswith("gp,gp,150,200,boolean_matrix,hard,,,,")
    with Engine(lake) as eng:
        assert eng.query("SELECT technique, name FROM techniques").rows() == [("net_vlad", "net_vlad")]


def test_ingest_vme_takes_max_ratio_and_replace(tmp_path):
    run_dir = tmp_path / "logs" / "exp" / "2024-05-01_10-00-00"
    run_dir.mkdir(parents=True)
    rng = np.random.default_rng(5)
    np.save(run_dir / "queries_descriptors.npy", rng.random((3, 8)).astype(np.float32))
    np.save(run_dir / "database_descriptors.npy", rng.random((4, 8)).astype(np.float32))
    (run_dir / "queries_images_paths.txt").write_text(
        "".join(f"q/@{e}@{n}@.jpg\n" for e, n in ((0, 0), (100, 0), (200, 0))))
    (run_dir / "database_images_paths.txt").write_text(
        "".join(f"db/@{e}@{n}@.jpg\n" for e, n in ((0, 5), (100, 5), (200, 5), (300, 5))))
    lake = tmp_path / "lake"
    assert run(lake, "ingest", "vme", run_dir, "-d", "Pitts", "-t", "MixVPR", "--max-ratio", "10").exit_code == 0
    res = run(lake, "ingest", "vme", run_dir, "-d", "pitts", "-t", "mixvpr")
    assert res.exit_code == 1 and "dataset name 'pitts' gives the id pitts, which lake" in str(res.exception)
    assert run(lake, "ingest", "vme", run_dir, "-d", "pitts", "-t", "mixvpr", "--replace").exit_code == 0
    res = run(lake, "datasets", "--format", "csv")
    assert res.output.strip().splitlines()[1].startswith("pitts,pitts,3,4,")
    assert ",25.0," in res.output  # gt_radius: the default 25 m
