"""`vpr ingest vprbench|matrix|descriptors`: summaries, and every bad input leaves the lake untouched."""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from click.testing import CliRunner
from conftest import VPRBENCH, require_shared
from test_ingest_safe_pickle import payloads, write_object_npy
from test_ingest_vprbench import TOY_GT, gt_array, precomputed, save_py2_style, write_vprbench_tree

from vpr_analytics.cli.main import cli, main
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError


def snapshot(root: Path) -> dict[str, tuple]:
    """Every file and folder under `root` with size, mtime and content hash."""
    out: dict[str, tuple] = {}
    if not root.exists():
        return out
    for dirpath, dirnames, filenames in os.walk(root):
        for d in dirnames:
            out[os.path.relpath(os.path.join(dirpath, d), root) + "/"] = ()
        for f in filenames:
            p = Path(dirpath, f)
            st = p.stat()
            out[os.path.relpath(p, root)] = (st.st_size, st.st_mtime_ns, hashlib.sha256(p.read_bytes()).hexdigest())
    return out


def run(lake: Path, *args: str):
    return CliRunner().invoke(cli, ["--lake", str(lake), *[str(a) for a in args]])


@pytest.fixture
def lake(tmp_path) -> Path:
    """A lake holding dataset `toy` (3 queries x 4 refs, technique `first`) and the VPR-Bench toy tree."""
    root = tmp_path / "lake"
    np.save(tmp_path / "first.npy", np.arange(12, dtype=np.float64).reshape(3, 4))
    res = run(root, "ingest", "matrix", tmp_path / "first.npy", "--dataset", "toy", "--technique", "first",
              "--gt-tolerance", "0")
    assert res.exit_code == 0, res.output
    res = run(root, "ingest", "vprbench", write_vprbench_tree(tmp_path / "vb"), "--dataset", "toy_set")
    assert res.exit_code == 0, res.output
    return root


def test_matrix_summary_and_tables(lake, tmp_path):
    # distances: smaller is better, so query q's best ref is the smallest entry
    dist = np.array([[3.0, 1.0, 2.0, 9.0], [0.5, 4.0, 4.0, 4.0], [7.0, 7.0, 7.0, 6.0]])
    np.save(tmp_path / "d.npy", dist)
    res = run(lake, "ingest", "matrix", tmp_path / "d.npy", "-d", "toy", "-t", "My Dist", "--gt-tolerance", "0",
              "--distance")
    assert res.exit_code == 0, res.output
    assert "ingested dataset toy: 3 queries x 4 refs, 1 technique(s): my_dist" in res.output
    assert "scores 12" in res.output and "outcomes 3" in res.output
    with Engine(lake) as eng:
        tech = eng.query("SELECT technique, descriptor FROM techniques WHERE dataset = 'toy' ORDER BY technique")
        out = eng.query("SELECT top1_ref_id, top1_score, correct FROM outcomes WHERE technique = 'my_dist' "
                        "ORDER BY query_id")
    assert tech.rows() == [("first", "similarity matrix from first.npy"),
                           ("my_dist", "similarity matrix from d.npy (distance negated)")]
    # argmin of the distances: refs 1, 0, 3 with scores -1, -0.5, -6; GT "same index": only query 0 wrong
    assert out.rows() == [(1, -1.0, False), (0, -0.5, False), (3, -6.0, False)]


@pytest.mark.parametrize("fmt", ["csv", "parquet", "npz"])
def test_matrix_formats_with_gt_files(tmp_path, fmt):
    sim = np.array([[0.9, 0.1, 0.0], [0.2, 0.3, 0.8]])
    path = tmp_path / f"s.{fmt}"
    if fmt == "csv":
        path.write_text("a,b,c\n0.9,0.1,0\n0.2,0.3,0.8\n")
    elif fmt == "parquet":
        pl.DataFrame({"r0": sim[:, 0], "r1": sim[:, 1], "r2": sim[:, 2]}).write_parquet(path)
    else:
        np.savez(path, other=np.zeros(2), sims=sim)
    (tmp_path / "gt.csv").write_text("query_id,ref_id\n0,0\n1,1\n")
    res = run(tmp_path / "lake", "ingest", "matrix", path, "-d", "d", "-t", "t", "--gt", tmp_path / "gt.csv",
              *(["--key", "sims"] if fmt == "npz" else []))
    assert res.exit_code == 0, res.output
    with Engine(tmp_path / "lake") as eng:
        assert eng.query("SELECT correct FROM outcomes ORDER BY query_id")["correct"].to_list() == [True, False]


def test_matrix_with_tutorial_gt_layout(tmp_path):
    # VPR_Tutorial's GThard is refs x queries by that format: 3 refs x 2 queries here, read as rq
    np.save(tmp_path / "s.npy", np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]))
    np.savez(tmp_path / "gt.npz", GThard=np.array([[0, 0], [1, 0], [0, 1]], dtype=bool),
             GTsoft=np.ones((3, 2), dtype=bool))
    res = run(tmp_path / "lake", "ingest", "matrix", tmp_path / "s.npy", "-d", "d", "-t", "t",
              "--gt", tmp_path / "gt.npz", "--gt-key", "GThard")
    assert res.exit_code == 0, res.output
    with Engine(tmp_path / "lake") as eng:
        assert eng.query("SELECT correct FROM outcomes ORDER BY query_id")["correct"].to_list() == [True, True]


def test_descriptors_command(tmp_path):
    q = np.array([[1.0, 0.0], [0.0, 1.0]])
    r = np.array([[0.0, 2.0], [3.0, 0.0], [1.0, 1.0]])
    np.save(tmp_path / "q.npy", q)
    np.save(tmp_path / "r.npy", r)
    for metric, best in (("cosine", [1, 0]), ("l2", [2, 0])):
        # cosine: q0 is parallel to r1, q1 to r0. l2: q0 -> r2 at distance 1 (r0: sqrt 5, r1: 2);
        # q1 -> r0 and r2 both at distance 1, the tie goes to the lowest id, r0
        res = run(tmp_path / "lake", "ingest", "descriptors", "-d", "desc", "-t", metric, "--queries",
                  tmp_path / "q.npy", "--refs", tmp_path / "r.npy", "--gt-tolerance", "1", "--metric", metric)
        assert res.exit_code == 0, res.output
        with Engine(tmp_path / "lake") as eng:
            got = eng.query("SELECT top1_ref_id FROM outcomes WHERE technique = $t ORDER BY query_id", {"t": metric})
        assert got["top1_ref_id"].to_list() == best
    with Engine(tmp_path / "lake") as eng:
        desc = eng.query("SELECT descriptor FROM techniques ORDER BY technique")["descriptor"].to_list()
    assert desc == ["descriptors q.npy x r.npy, cosine similarity", "descriptors q.npy x r.npy, l2 distance negated"]


def test_vprbench_command_notes_and_technique_filter(tmp_path, capsys):
    root = write_vprbench_tree(tmp_path / "vb")
    res = run(tmp_path / "lake", "ingest", "vprbench", root, "--dataset", "TOY_SET", "--technique", "TechA")
    assert res.exit_code == 0, res.output
    assert "ingested dataset toy_set: 3 queries x 4 refs, 1 technique(s): techa" in res.output
    # through main(), as the console script runs it: the disagreement note goes to stderr
    main(["--lake", str(tmp_path / "lake2"), "ingest", "vprbench", str(root), "--dataset", "toy_set"])
    captured = capsys.readouterr()
    assert "2 technique(s): tech-b, techa" in captured.out
    assert "note: tech-b: stored top-1 ids disagree with the matrix argmax on 1 of 3 queries" in captured.err


# --- errors: one line, exit 1, the lake byte-for-byte as it was ----------------------------------

def error_cases(tmp: Path) -> dict[str, tuple[list, str]]:
    good = tmp / "good.npy"
    np.save(good, np.ones((3, 4)))
    cases: dict[str, tuple[list, str]] = {}

    def matrix(name: str, array: np.ndarray | None, problem: str, *extra, gt=("--gt-tolerance", "0")) -> None:
        path = tmp / f"{name}.npy"
        if array is not None:
            np.save(path, array)
        cases[name] = (["ingest", "matrix", path, "-d", "toy", "-t", "new", *gt, *extra], problem)

    matrix("missing", None, r"missing\.npy: no such file")
    (tmp / "corrupt.npy").write_bytes(b"\x93NUMPY garbage")
    cases["corrupt"] = (["ingest", "matrix", tmp / "corrupt.npy", "-d", "toy", "-t", "new", "--gt-tolerance", "0"],
                        r"corrupt\.npy: not a readable \.npy file")
    (tmp / "corrupt.parquet").write_bytes(b"PAR1 not really")
    cases["corrupt parquet"] = (["ingest", "matrix", tmp / "corrupt.parquet", "-d", "toy", "-t", "new",
                                 "--gt-tolerance", "0"], r"corrupt\.parquet: not a readable Parquet file")
    matrix("vector", np.ones(4), r"vector\.npy: the score matrix must be a 2-D array, got shape \(4,\)")
    matrix("cube", np.ones((3, 4, 2)), r"cube\.npy: the score matrix must be a 2-D array, got shape \(3, 4, 2\)")
    matrix("empty", np.ones((0, 4)), r"empty\.npy: the score matrix is empty")
    nan = np.ones((3, 4))
    nan[1, 2] = np.nan
    matrix("nan", nan, r"nan\.npy: 1 NaN or infinite value\(s\) in the scores, first at \(1, 2\)")
    inf = np.ones((3, 4))
    inf[2, 0] = -np.inf
    matrix("inf", inf, r"inf\.npy: 1 NaN or infinite value\(s\) in the scores, first at \(2, 0\)")
    save_py2_style(tmp / "gt2.npy", gt_array(TOY_GT[:2]))
    matrix("qr mismatch", np.ones((3, 4)), r"matrix is 3 x 4 but the ground truth has 2 queries and 4 references",
           gt=("--gt", tmp / "gt2.npy"))
    np.save(tmp / "gtbool.npy", np.ones((3, 5), dtype=bool))
    matrix("gt shape", np.ones((3, 4)), r"gtbool\.npy: GT matrix is 3 x 5 \(as qr\) but the scores \(--layout qr\) are 3 queries x 4",
           gt=("--gt", tmp / "gtbool.npy"))
    (tmp / "gt.csv").write_text("0,0\n1,7\n")
    matrix("gt out of range", np.ones((3, 4)), r"gt\.csv: line 2: ref id 7 is out of range 0\.\.3", gt=("--gt", tmp / "gt.csv"))
    matrix("gt missing", np.ones((3, 4)), r"nogt\.npy: no such file", gt=("--gt", tmp / "nogt.npy"))
    matrix("no gt", np.ones((3, 4)), "give exactly one of --gt FILE and --gt-tolerance N", gt=())
    matrix("other gt", np.ones((3, 4)), "dataset toy is already in the lake with a different ground truth",
           gt=("--gt-tolerance", "1"))
    evil = write_object_npy(tmp / "evil.npy", payloads(tmp / "marker")["os.system"][0])
    cases["evil scores"] = (["ingest", "matrix", evil, "-d", "toy", "-t", "new", "--gt-tolerance", "0"],
                            r"evil\.npy: refuses to load os\.system: pickles can run code")

    vb = write_vprbench_tree(tmp / "vb")
    cases["vprbench root missing"] = (["ingest", "vprbench", tmp / "nope", "--dataset", "toy_set"],
                                      r"nope: no such folder")
    cases["vprbench unknown dataset"] = (["ingest", "vprbench", vb, "--dataset", "gardens"],
                                         r"unknown dataset 'gardens' under .*precomputed_matches; it has: Toy_Set")
    cases["vprbench unknown technique"] = (["ingest", "vprbench", vb, "--dataset", "toy_set", "-t", "netvlad"],
                                           r"unknown technique 'netvlad' under .*Toy_Set; it has: tech-b, techa")
    evil_tree = write_vprbench_tree(tmp / "evil_vb")
    write_object_npy(evil_tree / "datasets" / "Toy_Set" / "ground_truth_new.npy",
                     payloads(tmp / "marker")["builtins.exec"][0])
    cases["vprbench evil gt"] = (["ingest", "vprbench", evil_tree, "--dataset", "toy_set"],
                                 r"ground_truth_new\.npy: refuses to load builtins\.exec: pickles can run code")
    nan_tree = write_vprbench_tree(tmp / "nan_vb")
    bad = np.array([[np.nan, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]])
    save_py2_style(nan_tree / "precomputed_matches" / "Toy_Set" / "TechA" / "precomputed_data_corrected.npy",
                   precomputed(bad, np.array([1, 1, 2])))
    cases["vprbench nan"] = (["ingest", "vprbench", nan_tree, "--dataset", "toy_set"],
                             r"TechA/precomputed_data_corrected\.npy \(technique techa\): 1 NaN or infinite score")
    cases["descriptor dims"] = (["ingest", "descriptors", "-d", "toy", "-t", "new", "--queries", good,
                                 "--refs", _save(tmp / "r3.npy", np.ones((4, 3))), "--gt-tolerance", "0"],
                                r"descriptor dimensions differ: .*good\.npy has 4 per query, .*r3\.npy has 3")
    cases["descriptor nan"] = (["ingest", "descriptors", "-d", "toy", "-t", "new", "--queries", good,
                                "--refs", tmp / "nan.npy", "--gt-tolerance", "0"],
                               r"nan\.npy: 1 NaN or infinite value\(s\) in the descriptors")
    return cases


def _save(path: Path, a: np.ndarray) -> Path:
    np.save(path, a)
    return path


@pytest.mark.parametrize("case", [
    "missing", "corrupt", "corrupt parquet", "vector", "cube", "empty", "nan", "inf", "qr mismatch", "gt shape",
    "gt out of range", "gt missing", "no gt", "other gt", "evil scores", "vprbench root missing",
    "vprbench unknown dataset", "vprbench unknown technique", "vprbench evil gt", "vprbench nan",
    "descriptor dims", "descriptor nan",
])
def test_bad_input_is_one_error_line_and_lake_untouched(lake, tmp_path, case):
    inputs = tmp_path / "inputs"
    inputs.mkdir()
    args, problem = error_cases(inputs)[case]
    before = snapshot(lake)
    res = run(lake, *args)
    assert res.exit_code == 1, (res.output, res.exception)
    assert isinstance(res.exception, VprError), repr(res.exception)
    line = f"Error: {res.exception}"
    assert "\n" not in line
    assert re.search(problem, line), line
    assert snapshot(lake) == before
    assert not (inputs / "marker").exists()


def test_error_through_main_prints_one_line(lake, tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        main(["--lake", str(lake), "ingest", "matrix", str(tmp_path / "none.npy"), "-d", "toy", "-t", "x",
              "--gt-tolerance", "0"])
    assert info.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("Error: ") and "none.npy: no such file" in err[0]


def test_failed_ingest_creates_no_lake(tmp_path):
    res = run(tmp_path / "fresh", "ingest", "matrix", tmp_path / "none.npy", "-d", "d", "-t", "t",
              "--gt-tolerance", "0")
    assert res.exit_code == 1
    assert not (tmp_path / "fresh").exists()


@pytest.mark.slow
def test_real_vprbench_cli(tmp_path):
    require_shared(VPRBENCH)
    res = run(tmp_path / "lake", "ingest", "vprbench", VPRBENCH, "--dataset", "corridor", "-t", "HOG", "-t", "netvlad")
    assert res.exit_code == 0, res.output
    assert "ingested dataset corridor: 111 queries x 111 refs, 2 technique(s): hog, netvlad" in res.output


def test_ingesting_a_technique_again_replaces_it(lake, tmp_path):
    # `first` was arange(12) (top-1 = ref 3 everywhere); the new matrix puts each query's maximum on ref 0
    np.save(tmp_path / "again.npy", np.array([[9.0, 0, 0, 0], [9.0, 0, 0, 0], [9.0, 0, 0, 0]]))
    # `FIRST` gives the id of `first` under another name: refused, unless --replace says so
    res = run(lake, "ingest", "matrix", tmp_path / "again.npy", "-d", "toy", "-t", "FIRST", "--gt-tolerance", "0")
    assert res.exit_code == 1 and "technique name 'FIRST' gives the id first" in str(res.exception)
    res = run(lake, "ingest", "matrix", tmp_path / "again.npy", "-d", "toy", "-t", "FIRST", "--gt-tolerance", "0",
              "--replace")
    assert res.exit_code == 0, res.output
    with Engine(lake) as eng:
        got = eng.query("SELECT technique, top1_ref_id, correct FROM outcomes WHERE dataset = 'toy' ORDER BY query_id")
        n = eng.query("SELECT count(*) AS n FROM scores WHERE dataset = 'toy'")["n"][0]
    assert got.rows() == [("first", 0, True), ("first", 0, False), ("first", 0, False)]
    assert n == 12
