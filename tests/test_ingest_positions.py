"""Positions and the GT of a radius: CSVs, @utm_east@utm_north@ file names, the positions table,
`vpr ingest matrix|descriptors|images` with positions, and `vpr ingest vme` on a VPR-methods-evaluation
style run folder built here."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from test_ingest_images import make_gardens

from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError
from vpr_analytics.ingest.positions import Positions, align, gt_from_positions, read_positions, utm_from_name


def run(lake, *args):
    return CliRunner().invoke(cli, ["--lake", str(lake), *[str(a) for a in args]])


def pos(xy, side="query") -> Positions:
    a = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    return Positions(side, a[:, 0].copy(), a[:, 1].copy(), None, "test")


def test_utm_from_vme_file_names():
    # Pitts30k / VPR-datasets-downloader style: @east@north@zone@band@lat@lon@...@.jpg
    name = "database/@0584326.42@4477242.27@17@T@040.44581@-080.00294@000015@00@@@@@@pitch1_yaw1@.jpg"
    assert utm_from_name(name, "list") == (584326.42, 4477242.27)
    # only the file name is read: an @ in a folder name does not count
    assert utm_from_name("runs@2024/x/@10.5@-3@.jpg", "list") == (10.5, -3.0)
    # the first two numeric fields after the first @: an empty field is skipped
    assert utm_from_name("@@7@8@.jpg", "list") == (7.0, 8.0)
    for bad in ("img_0001.jpg", "@12@.jpg", "@abc@def@.jpg", "@nan@1@.jpg"):
        with pytest.raises(VprError, match="does not hold positions in the VPR-methods-evaluation style"):
            utm_from_name(bad, "list")


def test_position_csv_formats(tmp_path):
    for text in ("x,y\n0,0\n10,0\n", "0,0\n10,0\n", "East;North\n0;0\n10;0\n", "\ufeffutm_east,utm_north\n0,0\n10,0\n"):
        (tmp_path / "p.csv").write_text(text)
        p = read_positions(tmp_path / "p.csv", "ref")
        assert p.x.tolist() == [0.0, 10.0] and p.y.tolist() == [0.0, 0.0] and p.names is None, text
    (tmp_path / "n.csv").write_text("b.jpg,10,1\na.jpg,0,2\n")
    p = read_positions(tmp_path / "n.csv", "query")
    assert p.names == ["b.jpg", "a.jpg"]
    # matched by name to the ingest's images (full name, else the file name)
    aligned = align(p, 2, ["sub/a.jpg", "sub/b.jpg"])
    assert aligned.x.tolist() == [0.0, 10.0] and aligned.y.tolist() == [2.0, 1.0]
    with pytest.raises(VprError, match=r"no position for query image 'c\.jpg'"):
        align(p, 2, ["a.jpg", "c.jpg"])
    with pytest.raises(VprError, match="2 positions but 3 query images"):
        align(p, 3)
    (tmp_path / "names.txt").write_text("q/@1@2@.jpg\n\nq/@3@4@.jpg\n")
    p = read_positions(tmp_path / "names.txt", "query")
    assert p.x.tolist() == [1.0, 3.0] and p.names == ["q/@1@2@.jpg", "q/@3@4@.jpg"]
    for text, problem in (("x,y\n0,zero\n", "x and y must be finite numbers"), ("", "empty"),
                          ("lat,lon\n1,2\n", "names no x and y columns"), ("1,2,3\n", "3 columns without a header"),
                          ("x,y\n", "has a header but no rows"), ("x,z\n1,2\n", "names x but not y")):
        (tmp_path / "bad.csv").write_text(text)
        with pytest.raises(VprError, match=problem):
            read_positions(tmp_path / "bad.csv", "ref")


def test_radius_is_inclusive_hand_worked():
    # query at (0, 0); refs at distance 25 (on an axis), just over 25, 25 (3-4-5 triangle x 5), 5
    q = pos([[0, 0]])
    r = pos([[25, 0], [25.0001, 0], [15, 20], [3, 4], [-30, 0]], "ref")
    assert gt_from_positions(q, r, 25.0).lists() == [[0, 2, 3]]
    assert gt_from_positions(q, r, 5.0).lists() == [[3]]
    assert gt_from_positions(q, r, 0.0).lists() == [[]]


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 12), st.integers(1, 12), st.floats(0, 60), st.integers(0, 2**31 - 1))
def test_radius_gt_matches_brute_force(n_q, n_r, radius, seed):
    rng = np.random.default_rng(seed)
    # integer coordinates make exact boundary distances common
    qxy = rng.integers(0, 50, (n_q, 2)).astype(float) + 500_000.0
    rxy = rng.integers(0, 50, (n_r, 2)).astype(float) + 500_000.0
    got = gt_from_positions(pos(qxy), pos(rxy, "ref"), radius).matrix()
    d2 = ((qxy[:, None, :] - rxy[None, :, :]) ** 2).sum(axis=2)
    assert np.array_equal(got, d2 <= radius * radius)


def write_csv(path: Path, xy: np.ndarray, names: list[str] | None = None) -> Path:
    lines = ["name,x,y" if names else "x,y"]
    for i, (x, y) in enumerate(xy):
        lines.append(f"{names[i]},{float(x)!r},{float(y)!r}" if names else f"{float(x)!r},{float(y)!r}")
    path.write_text("\n".join(lines) + "\n")
    return path


def test_ingest_matrix_with_positions_and_radius_sweep(tmp_path):
    # 4 queries and 5 refs on a street, x in metres; similarity peaks at the listed refs
    qxy = np.array([[0, 0], [20, 0], [40, 0], [100, 0]], float)
    rxy = np.array([[0, 0], [10, 0], [30, 0], [45, 0], [200, 0]], float)
    sim = np.array([[0.9, 0.5, 0.1, 0.0, 0.0],    # q0 -> r0 (0 m)
                    [0.1, 0.2, 0.8, 0.3, 0.0],    # q1 -> r2 (10 m)
                    [0.7, 0.1, 0.2, 0.3, 0.0],    # q2 -> r0 (40 m), r3 (5 m) ranks 2nd
                    [0.0, 0.0, 0.0, 0.1, 0.9]])   # q3 -> r4 (100 m); no ref within 25 m
    np.save(tmp_path / "s.npy", sim)
    qcsv, rcsv = write_csv(tmp_path / "q.csv", qxy), write_csv(tmp_path / "r.csv", rxy)
    lake = tmp_path / "lake"
    res = run(lake, "ingest", "matrix", tmp_path / "s.npy", "-d", "street", "-t", "t", "--query-positions", qcsv,
              "--ref-positions", rcsv)
    assert res.exit_code == 0, res.output
    with Engine(lake) as eng:
        ds = eng.query("SELECT gt_kind, gt_variant, gt_tolerance, gt_radius, frame_aligned FROM datasets").rows()
        gt = eng.query("SELECT query_id, ref_id FROM ground_truth ORDER BY ALL").rows()
        stored = eng.query("SELECT side, image_id, x, y, name FROM positions ORDER BY side, image_id").rows()
        correct = eng.query("SELECT correct FROM outcomes ORDER BY query_id")["correct"].to_list()
    assert ds == [("positions", "hard", None, 25.0, None)]
    # within 25 m: q0 {r0 0, r1 10}; q1 {r0 20, r1 10, r2 10, r3 25 (inclusive)}; q2 {r2 10, r3 5}; q3 none
    assert gt == [(0, 0), (0, 1), (1, 0), (1, 1), (1, 2), (1, 3), (2, 2), (2, 3)]
    assert stored[0] == ("query", 0, 0.0, 0.0, None) and len(stored) == 9
    assert correct == [True, True, False, False]
    res = run(lake, "metrics", "-d", "street", "--sweep", "radius=5,10,25,40,100", "--format", "csv")
    assert res.exit_code == 0, res.output
    lines = res.output.strip().splitlines()
    assert lines[0] == "technique,radius,r_at_1,r_at_5"
    # top-1 distances: q0 0, q1 10, q2 40, q3 100; nearest among the top 5: q0 0, q1 10, q2 5 (r3), q3 55 (r3)
    # R@1: <=5: 1/4; <=10: 2/4; <=25: 2/4; <=40: 3/4; <=100: 4/4
    # R@5: <=5: q0, q2 -> 2/4; <=10: 3/4; <=25: 3/4; <=40: 3/4; <=100: 4/4
    got = [tuple(line.split(",")) for line in lines[1:]]
    assert got == [("t", "5.0", "0.25", "0.5"), ("t", "10.0", "0.5", "0.75"), ("t", "25.0", "0.5", "0.75"),
                   ("t", "40.0", "0.75", "0.75"), ("t", "100.0", "1.0", "1.0")]
    res = run(lake, "metrics", "-d", "street", "--sweep", "tolerance=0,1")
    assert res.exit_code == 1 and "cannot sweep tolerance: dataset street is not recorded as frame-aligned" in str(res.exception)


def test_positions_option_errors(tmp_path):
    np.save(tmp_path / "s.npy", np.eye(3))
    q = write_csv(tmp_path / "q.csv", np.zeros((3, 2)))
    lake = tmp_path / "lake"
    cases = [
        (["--query-positions", q], "give both --query-positions and --ref-positions"),
        (["--radius", "10", "--gt-tolerance", "0"], "--radius needs --query-positions"),
        (["--query-positions", q, "--ref-positions", write_csv(tmp_path / "r4.csv", np.zeros((4, 2)))],
         "4 positions but 3 ref images"),
        (["--query-positions", q, "--ref-positions", q, "--radius", "5", "--gt-tolerance", "1"],
         "--radius builds the GT from positions; it cannot be combined with --gt-tolerance N"),
        (["--query-positions", q, "--ref-positions", tmp_path / "none.csv"], "none.csv: no such file or folder"),
    ]
    for extra, problem in cases:
        res = run(lake, "ingest", "matrix", tmp_path / "s.npy", "-d", "d", "-t", "t", *extra)
        assert res.exit_code == 1 and problem in str(res.exception), (extra, res.exception)
    assert not lake.exists()
    # positions beside a GT file are stored (for radius sweeps); the GT stays the file's
    res = run(lake, "ingest", "matrix", tmp_path / "s.npy", "-d", "d", "-t", "t", "--gt-tolerance", "0",
              "--query-positions", q, "--ref-positions", q)
    assert res.exit_code == 0, res.output
    with Engine(lake) as eng:
        assert eng.query("SELECT gt_tolerance, gt_radius, frame_aligned FROM datasets").rows() == [(0, None, True)]
        assert eng.query("SELECT count(*) AS n FROM positions")["n"][0] == 6


def test_ingest_descriptors_with_name_lists(tmp_path):
    names_q = [f"queries/@{x}@0@.jpg" for x in (0, 50)]
    names_r = [f"db/@{x}@0@.jpg" for x in (2, 48, 90)]
    (tmp_path / "q.txt").write_text("\n".join(names_q))
    (tmp_path / "r.txt").write_text("\n".join(names_r))
    np.save(tmp_path / "qd.npy", np.array([[1.0, 0.0], [0.0, 1.0]]))
    np.save(tmp_path / "rd.npy", np.array([[1.0, 0.1], [0.1, 1.0], [0.0, 1.0]]))
    res = run(tmp_path / "lake", "ingest", "descriptors", "-d", "d", "-t", "t", "--queries", tmp_path / "qd.npy",
              "--refs", tmp_path / "rd.npy", "--query-positions", tmp_path / "q.txt", "--ref-positions",
              tmp_path / "r.txt", "--radius", "10")
    assert res.exit_code == 0, res.output
    with Engine(tmp_path / "lake") as eng:
        assert eng.query("SELECT query_id, ref_id FROM ground_truth ORDER BY ALL").rows() == [(0, 0), (1, 1)]
        # cosine: q1 = (0, 1) is parallel to r2 (90 m away), so it is wrong; q0 -> r0 is right
        assert eng.query("SELECT correct FROM outcomes ORDER BY query_id")["correct"].to_list() == [True, False]
        assert eng.query("SELECT name FROM positions WHERE side = 'ref' ORDER BY image_id")["name"].to_list() == names_r


def test_ingest_images_with_positions_matched_by_name(tmp_path):
    data = make_gardens(tmp_path / "raw")
    # frames 10 m apart along a line; rows shuffled: matched by file name
    names = [f"Image{i:03d}.jpg" for i in range(6)]
    order = [3, 0, 5, 1, 4, 2]
    csv = tmp_path / "pos.csv"
    csv.write_text("name,x,y\n" + "".join(f"{names[i]},{10 * i},0\n" for i in order))
    lake = tmp_path / "lake"
    res = CliRunner().invoke(cli, ["--lake", str(lake), "ingest", "images", "--dataset", "gardens", "--data-dir",
                                   str(data), "-t", "sad", "--quiet", "--query-positions", str(csv),
                                   "--ref-positions", str(csv), "--radius", "15"])
    assert res.exit_code == 0, (res.output, res.exception)
    with Engine(lake) as eng:
        ds = eng.query("SELECT gt_kind, gt_radius, gt_tolerance FROM datasets").rows()
        n_gt = eng.query("SELECT count(*) AS n FROM ground_truth")["n"][0]
        xs = eng.query("SELECT x FROM positions WHERE side = 'query' ORDER BY image_id")["x"].to_list()
    # radius 15 at 10 m spacing: +-1 frame, 2 + 3 + 3 + 3 + 3 + 2 pairs; no tolerance is recorded for a radius GT
    assert ds == [("positions", 15.0, None)] and n_gt == 16
    assert xs == [0.0, 10.0, 20.0, 30.0, 40.0, 50.0]


# --- VPR-methods-evaluation -----------------------------------------------------------------------

def make_vme(root: Path, *, with_log: bool = True, lists: bool = False) -> Path:
    """A VPR-methods-evaluation checkout after `main.py --save_descriptors`: images under data/,
    the run folder logs/exp/<timestamp>/ with the descriptors and info.log."""
    q_names = ["@100.0@0.0@q0@.jpg", "@200.0@0.0@q1@.jpg", "@300.0@0.0@q2@.jpg"]
    db_names = ["a/@100.0@10.0@d0@.jpg", "a/@150.0@0.0@d1@.jpg", "b/@205.0@0.0@d2@.jpg", "b/@400.0@0.0@d3@.jpg"]
    for side, names in (("queries", q_names), ("database", db_names)):
        for n in names:
            (root / "data" / side / n).parent.mkdir(parents=True, exist_ok=True)
            (root / "data" / side / n).write_bytes(b"")  # read for names only
    run_dir = root / "logs" / "exp" / "2024-05-01_10-00-00"
    run_dir.mkdir(parents=True)
    # database descriptors in sorted-path order (a/..., b/...); query q0 nearest d0, q1 nearest d3, q2 nearest d2
    np.save(run_dir / "database_descriptors.npy", np.array([[0, 0], [5, 0], [0, 5], [5, 5]], np.float32))
    np.save(run_dir / "queries_descriptors.npy", np.array([[0.1, 0], [5, 4.8], [0, 4.9]], np.float32))
    if with_log:
        (run_dir / "info.log").write_text(
            "2024-05-01 10:00:00 main.py --method=cosplace --database_folder=data/database --queries_folder=data/queries\n"
            "2024-05-01 10:00:00 Arguments: Namespace(positive_dist_threshold=25, method='cosplace', backbone='ResNet18', "
            "descriptors_dimension=2, database_folder='data/database', queries_folder='data/queries', num_workers=4, "
            "batch_size=4, log_dir='exp', device='cpu', recall_values=[1, 5, 10, 20], no_labels=False, "
            "num_preds_to_save=0, save_only_wrong_preds=False, image_size=None, save_descriptors=True, "
            "use_labels=True)\n2024-05-01 10:00:01 R@1: 33.3, R@5: 100.0\n")
    if lists:
        (run_dir / "queries_images_paths.txt").write_text("\n".join(q_names) + "\n")
        (run_dir / "database_images_paths.txt").write_text("\n".join(db_names) + "\n")
    return run_dir


def test_ingest_vme_run_folder(tmp_path, monkeypatch):
    run_dir = make_vme(tmp_path / "VPR-methods-evaluation")
    monkeypatch.chdir(tmp_path)  # not the tool's root: the folders are found from the run folder
    res = run(tmp_path / "lake", "ingest", "vme", run_dir, "-d", "toy")
    assert res.exit_code == 0, (res.output, res.exception)
    assert "ingested dataset toy: 3 queries x 4 refs, 1 technique(s): cosplace" in res.output
    with Engine(tmp_path / "lake") as eng:
        out = eng.query("SELECT query_id, top1_ref_id, CAST(top1_score AS DOUBLE) AS s, correct FROM outcomes "
                        "ORDER BY query_id").rows()
        gt = eng.query("SELECT query_id, ref_id FROM ground_truth ORDER BY ALL").rows()
        ds = eng.query("SELECT gt_kind, gt_radius, source FROM datasets").rows()
        names = eng.query("SELECT name FROM positions WHERE side = 'ref' ORDER BY image_id")["name"].to_list()
    # within 25 m (positive_dist_threshold): q0 (100, 0) -> d0 (100, 10); q1 (200, 0) -> d2 (205, 0); q2 none
    assert gt == [(0, 0), (1, 2)]
    # minus L2: q0 -> d0 at 0.1; q1 (5, 4.8) -> d3 (5, 5) at 0.2 (wrong place); q2 (0, 4.9) -> d2 at 0.1
    assert [(q, r, c) for q, r, _, c in out] == [(0, 0, True), (1, 3, False), (2, 2, False)]
    assert [s for _, _, s, _ in out] == pytest.approx([-0.1, -0.2, -0.1], abs=1e-6)
    assert ds[0][:2] == ("positions", 25.0) and ds[0][2].startswith("vme ")
    assert names == ["a/@100.0@10.0@d0@.jpg", "a/@150.0@0.0@d1@.jpg", "b/@205.0@0.0@d2@.jpg", "b/@400.0@0.0@d3@.jpg"]
    res = run(tmp_path / "lake", "metrics", "-d", "toy", "--sweep", "radius=5,25,60", "--format", "csv")
    assert res.exit_code == 0, res.output
    # top-1 distances: q0 10, q1 200, q2 (300,0)-(205,0) 95; nearest in the top 5 (all 4 refs): 10, 5, 95
    assert res.output.strip().splitlines()[1:] == ["cosplace,5.0,0.0,0.3333333333333333",
                                                   "cosplace,25.0,0.3333333333333333,0.6666666666666666",
                                                   "cosplace,60.0,0.3333333333333333,0.6666666666666666"]


def test_ingest_vme_lists_and_errors(tmp_path):
    run_dir = make_vme(tmp_path / "vme", with_log=False, lists=True)
    res = run(tmp_path / "lake", "ingest", "vme", run_dir, "-d", "toy")
    assert res.exit_code == 1 and "name the technique with --technique" in str(res.exception)
    res = run(tmp_path / "lake", "ingest", "vme", run_dir, "-d", "toy", "-t", "mixvpr", "--radius", "10")
    assert res.exit_code == 0, res.output
    with Engine(tmp_path / "lake") as eng:
        assert eng.query("SELECT query_id, ref_id FROM ground_truth ORDER BY ALL").rows() == [(0, 0), (1, 2)]
    # explicit lists and folders (VPR-methods-evaluation's <folder>_images_paths.txt beside the folder)
    root = tmp_path / "vme"
    (root / "data" / "queries_images_paths.txt").write_text("@100@0@.jpg\n@200@0@.jpg\n")
    res = run(tmp_path / "lake2", "ingest", "vme", run_dir, "-d", "toy", "-t", "x", "--queries-folder",
              root / "data" / "queries")
    assert res.exit_code == 1 and "2 queries image names but" in str(res.exception)
    (tmp_path / "bad.txt").write_text("q0.jpg\nq1.jpg\nq2.jpg\n")
    res = run(tmp_path / "lake2", "ingest", "vme", run_dir, "-d", "toy", "-t", "x", "--queries-list",
              tmp_path / "bad.txt")
    assert res.exit_code == 1 and "'q0.jpg' does not hold positions" in str(res.exception)
    (run_dir / "database_images_paths.txt").unlink()
    res = run(tmp_path / "lake2", "ingest", "vme", run_dir, "-d", "toy", "-t", "x")
    assert res.exit_code == 1 and "cannot tell the database images' names" in str(res.exception)
    res = run(tmp_path / "lake2", "ingest", "vme", tmp_path, "-d", "toy")
    assert res.exit_code == 1 and "run VPR-methods-evaluation's main.py with --save_descriptors" in str(res.exception)
    assert not (tmp_path / "lake2").exists()
