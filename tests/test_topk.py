"""Top-K storage at ingest (issue 9): selection, score_stats, outcomes from the full matrix, CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import VPRBENCH, require_shared
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from reference import topk as ref

from vpr_analytics.cli.main import cli, main
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError
from vpr_analytics.ingest.core import TechniqueMatrix, ingest
from vpr_analytics.ingest.ground_truth import GroundTruth
from vpr_analytics.ingest.top_k import check_top_k, query_blocks, top_k_block
from vpr_analytics.lake import Lake

HYP = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def topk_lake(root: Path, dataset: str, matrices: dict[str, np.ndarray], gt, top_k: int | None) -> Lake:
    """Like conftest.build_lake, with the storage mode `top_k` (None = full)."""
    lake = Lake(root)
    some = next(iter(matrices.values()))
    if not isinstance(gt, GroundTruth):
        gt = GroundTruth.from_lists(gt, some.shape[1], kind="test", source="test")
    ingest(lake, dataset, gt, [TechniqueMatrix(t, m, "test", "test matrix") for t, m in matrices.items()],
           source="test", top_k=top_k)
    return lake


def stored(root: Path, technique: str = "a") -> dict[int, list[int]]:
    with Engine(root) as eng:
        rows = eng.query("SELECT query_id, ref_id FROM scores WHERE technique = $t ORDER BY query_id, ref_id",
                         {"t": technique})
    out: dict[int, list[int]] = {}
    for q, r in rows.iter_rows():
        out.setdefault(q, []).append(r)
    return out


def test_hand_worked_selection_ties_by_lowest_ref(tmp_path):
    m = np.array([[3, 2, 2, 1, 2, 0],    # K=3: 3 (ref 0), then the 2s at refs 1, 2, 4 -> refs 1, 2
                  [1, 1, 1, 1, 1, 1],    # constant: the lowest ids 0, 1, 2
                  [0, 5, 0, 5, 0, 5]],   # 5s at refs 1, 3, 5: all three
                 dtype=float)
    lake = topk_lake(tmp_path / "l", "toy", {"a": m}, [[0], [5], [2]], top_k=3)
    assert stored(lake.root) == {0: [0, 1, 2], 1: [0, 1, 2], 2: [1, 3, 5]}
    with Engine(lake.root) as eng:
        st_ = eng.query("SELECT * FROM score_stats ORDER BY query_id").rows(named=True)
        tech = eng.query("SELECT top_k FROM techniques").rows()
        out = eng.query("SELECT query_id, top1_ref_id, correct, first_correct_rank FROM outcomes ORDER BY query_id").rows()
    assert [(r["n_refs"], r["n_stored"], r["min_similarity"], r["max_similarity"], r["kth_similarity"]) for r in st_] == [
        (6, 3, 0.0, 3.0, 2.0), (6, 3, 1.0, 1.0, 1.0), (6, 3, 0.0, 5.0, 5.0)]
    assert tech == [(3,)]
    # outcomes from the full matrix: q1's GT ref 5 is outside the stored top 3 but its rank (6) is exact;
    # q2's GT ref 2 ranks after the three 5s and refs 0 (tie at 0, lower id): rank 5
    assert out == [(0, 0, True, 1), (1, 0, False, 6), (2, 1, False, 5)]


def test_full_ingest_writes_score_stats_too(tmp_path):
    m = np.array([[0.5, 0.25, 1.0], [2.0, 2.0, -1.0]])
    lake = topk_lake(tmp_path / "l", "toy", {"a": m}, [[2], [0]], top_k=None)
    with Engine(lake.root) as eng:
        rows = eng.query("SELECT n_refs, n_stored, min_similarity, max_similarity, kth_similarity "
                         "FROM score_stats ORDER BY query_id").rows()
        assert eng.query("SELECT top_k FROM techniques").rows() == [(None,)]
        assert eng.query("SELECT count(*) FROM scores").item() == 6
    assert rows == [(3, 3, 0.25, 1.0, 0.25), (3, 3, -1.0, 2.0, -1.0)]


@st.composite
def matrix_and_k(draw):
    q = draw(st.integers(1, 5))
    r = draw(st.integers(1, 9))
    elements = draw(st.sampled_from([st.integers(-2, 2).map(float),
                                     st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False, width=32)]))
    m = draw(arrays(np.float32, (q, r), elements=elements))
    return m, draw(st.integers(1, r + 2))


@HYP
@given(matrix_and_k())
def test_block_selection_matches_lexsort_reference(case):
    m, k = case
    rows, refs, kth = top_k_block(m, k)
    got = {q: sorted(int(r) for r in refs[rows == q]) for q in range(m.shape[0])}
    assert got == {q: ref.top_k_refs(m[q], k) for q in range(m.shape[0])}
    assert np.array_equal(kth, [ref.stats(m[q], k)["kth_similarity"] for q in range(m.shape[0])])


@HYP
@given(matrix_and_k(), st.booleans())
def test_score_stats_and_scores_match_numpy(tmp_path_factory, case, full):
    m, k = case
    top_k = None if full else k
    root = tmp_path_factory.mktemp("hyp") / "lake"
    gt = [[0] for _ in range(m.shape[0])]
    topk_lake(root, "hyp", {"a": m}, gt, top_k)
    with Engine(root) as eng:
        rows = eng.query("SELECT * FROM score_stats ORDER BY query_id").rows(named=True)
        n_rows = eng.query("SELECT count(*) FROM scores").item()
    assert [r["query_id"] for r in rows] == list(range(m.shape[0]))
    for q, row in enumerate(rows):
        want = ref.stats(m[q], top_k)
        assert {c: row[c] for c in want} == want
        # mean and population sd of the FULL vector, whatever is stored (the zscore estimator)
        full_row = m[q].astype(np.float64)
        assert row["mean_similarity"] == pytest.approx(full_row.mean(), rel=1e-12, abs=1e-9)
        assert row["sd_similarity"] == pytest.approx(full_row.std(), rel=1e-9, abs=1e-9)
    assert n_rows == m.shape[0] * (m.shape[1] if full else min(k, m.shape[1]))
    got = stored(root)
    assert got == {q: (list(range(m.shape[1])) if full else ref.top_k_refs(m[q], k)) for q in range(m.shape[0])}


def test_blocks_cover_every_query_once():
    spans = list(query_blocks(10, 3, cells=7))  # 7 // 3 = 2 queries per block
    assert spans == [(0, 2), (2, 4), (4, 6), (6, 8), (8, 10)]
    assert list(query_blocks(3, 100, cells=7)) == [(0, 1), (1, 2), (2, 3)]  # at least one query per block


def test_selection_across_blocks_equals_one_block(tmp_path, monkeypatch):
    rng = np.random.default_rng(3)
    m = rng.integers(0, 5, (23, 11)).astype(np.float32)
    one = topk_lake(tmp_path / "one", "d", {"a": m}, [[0]] * 23, top_k=4)
    import vpr_analytics.ingest.top_k as top_k_module

    monkeypatch.setattr(top_k_module, "BLOCK_CELLS", 30)  # 2 queries per block
    many = topk_lake(tmp_path / "many", "d", {"a": m}, [[0]] * 23, top_k=4)
    assert list(top_k_module.query_blocks(23, 11)) == [(i, min(i + 2, 23)) for i in range(0, 23, 2)]
    assert stored(one.root) == stored(many.root)
    with Engine(one.root) as a, Engine(many.root) as b:
        for table in ("score_stats", "outcomes"):
            sql = f"SELECT * EXCLUDE (dataset) FROM {table} ORDER BY technique, query_id"
            assert a.query(sql).equals(b.query(sql))


def test_outcomes_equal_full_mode_for_any_k(tmp_path):
    rng = np.random.default_rng(7)
    mats = {t: rng.integers(0, 6, (15, 12)).astype(float) for t in ("a", "b")}
    gt = [[int(q % 12), int((q + 5) % 12)] if q % 4 else [] for q in range(15)]
    full = topk_lake(tmp_path / "full", "d", mats, gt, None)
    sql = "SELECT * EXCLUDE (dataset) FROM outcomes ORDER BY technique, query_id"
    with Engine(full.root) as eng:
        want = eng.query(sql)
    for k in (1, 2, 5, 12, 40):
        lake = topk_lake(tmp_path / f"k{k}", "d", mats, gt, k)
        with Engine(lake.root) as eng:
            assert eng.query(sql).equals(want), f"K = {k}"


@pytest.mark.parametrize("bad", [0, -3])
def test_bad_top_k_is_refused(tmp_path, bad):
    with pytest.raises(VprError, match="--top-k must be at least 1"):
        topk_lake(tmp_path / "l", "d", {"a": np.eye(3)}, [[0], [1], [2]], bad)
    assert not (tmp_path / "l" / "scores").exists()


def test_check_top_k_types():
    check_top_k(None)
    check_top_k(np.int64(5))
    for bad in (True, 2.5, "3"):
        with pytest.raises(VprError, match="whole number"):
            check_top_k(bad)  # type: ignore[arg-type]


def test_replacing_a_technique_replaces_its_stats(tmp_path):
    lake = topk_lake(tmp_path / "l", "d", {"a": np.arange(12.0).reshape(3, 4), "b": np.ones((3, 4))},
                     [[0], [1], [2]], None)
    gt = GroundTruth.from_lists([[0], [1], [2]], 4, kind="test", source="test")
    ingest(lake, "d", gt, [TechniqueMatrix("a", -np.arange(12.0).reshape(3, 4), "t", "t")], source="t",
           replace_dataset=False, top_k=2)
    with Engine(lake.root) as eng:
        rows = eng.query("SELECT technique, count(*), min(n_stored), max(max_similarity) FROM score_stats "
                         "GROUP BY technique ORDER BY technique").rows()
        tk = eng.query("SELECT technique, top_k FROM techniques ORDER BY technique").rows()
    assert rows == [("a", 3, 2, 0.0), ("b", 3, 4, 1.0)]
    assert tk == [("a", 2), ("b", None)]


# --- CLI ------------------------------------------------------------------------------------------

def test_cli_ingest_matrix_top_k(tmp_path):
    m = np.array([[0.1, 0.9, 0.5, 0.2], [0.4, 0.3, 0.2, 0.1], [0.0, 0.1, 0.2, 0.3]])
    np.save(tmp_path / "m.npy", m)
    lake = tmp_path / "lake"
    res = CliRunner().invoke(cli, ["--lake", str(lake), "ingest", "matrix", str(tmp_path / "m.npy"), "-d", "toy",
                                   "-t", "hog", "--gt-tolerance", "0", "--top-k", "2"])
    assert res.exit_code == 0, res.output
    assert "scores 6" in res.output and "score_stats 3" in res.output
    assert "keep each query's 2 best of 4 references" in res.stderr
    assert stored(lake, "hog") == {0: [1, 2], 1: [0, 1], 2: [2, 3]}
    with Engine(lake) as eng:
        # GT i <-> i: q0 top-1 is ref 1 (wrong, GT rank 4), q1 ref 0 (wrong, rank 2), q2 ref 3 (wrong, rank 2)
        assert eng.query("SELECT top1_ref_id, correct, first_correct_rank FROM outcomes ORDER BY query_id").rows() == [
            (1, False, 4), (0, False, 2), (3, False, 2)]


@pytest.mark.parametrize("bad", ["0", "-1"])
def test_cli_bad_top_k(tmp_path, capsys, bad):
    np.save(tmp_path / "m.npy", np.eye(3))
    with pytest.raises(SystemExit) as info:
        main(["--lake", str(tmp_path / "lake"), "ingest", "matrix", str(tmp_path / "m.npy"),
              "-d", "toy", "-t", "hog", "--gt-tolerance", "0", "--top-k", bad])
    assert info.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"Error: --top-k must be at least 1 (the number of best references kept per query), got {bad}"]
    assert not (tmp_path / "lake" / "scores").exists()


@pytest.mark.parametrize("command", ["vprbench", "images"])
def test_cli_other_ingests_refuse_bad_top_k_first(tmp_path, command):
    args = [str(tmp_path), "-d", "x"] if command == "vprbench" else ["-d", "no-such-dataset"]
    res = CliRunner().invoke(cli, ["--lake", str(tmp_path / "lake"), "ingest", command, *args, "--top-k", "0"])
    assert res.exit_code == 1
    assert isinstance(res.exception, VprError) and "--top-k must be at least 1" in str(res.exception)


def test_cli_descriptors_top_k(tmp_path):
    rng = np.random.default_rng(0)
    np.save(tmp_path / "q.npy", rng.random((5, 8)))
    np.save(tmp_path / "r.npy", rng.random((6, 8)))
    lake = tmp_path / "lake"
    res = CliRunner().invoke(cli, ["--lake", str(lake), "ingest", "descriptors", "-d", "toy", "-t", "x",
                                   "--queries", str(tmp_path / "q.npy"), "--refs", str(tmp_path / "r.npy"),
                                   "--gt-tolerance", "1", "--top-k", "3"])
    assert res.exit_code == 0, res.output
    with Engine(lake) as eng:
        assert eng.query("SELECT count(*) FROM scores").item() == 15
        assert eng.query("SELECT top_k FROM techniques").item() == 3


def test_cli_ingest_vprbench_top_k(tmp_path):
    require_shared(VPRBENCH)
    full, top = tmp_path / "full", tmp_path / "top"
    runner = CliRunner()
    for lake, extra in ((full, []), (top, ["--top-k", "25"])):
        res = runner.invoke(cli, ["--lake", str(lake), "ingest", "vprbench", str(VPRBENCH), "-d", "corridor",
                                  "-t", "netvlad", "-t", "hog", *extra])
        assert res.exit_code == 0, res.output
    sql = "SELECT * EXCLUDE (dataset) FROM outcomes ORDER BY technique, query_id"
    with Engine(full) as a, Engine(top) as b:
        assert a.query(sql).equals(b.query(sql))
        n_q, n_r = b.query("SELECT n_queries, n_refs FROM datasets").row(0)
        assert b.query("SELECT count(*) FROM scores").item() == 2 * n_q * 25
        assert a.query("SELECT count(*) FROM scores").item() == 2 * n_q * n_r
        stats = "SELECT * EXCLUDE (dataset, n_stored, kth_similarity) FROM score_stats ORDER BY technique, query_id"
        assert a.query(stats).equals(b.query(stats))
        assert b.query("SELECT DISTINCT top_k FROM techniques").rows() == [(25,)]


@st.composite
def outcome_case(draw):
    q, r = draw(st.integers(1, 5)), draw(st.integers(1, 7))
    m = draw(arrays(np.float32, (q, r), elements=st.integers(-2, 2).map(float)))
    gt = [sorted(draw(st.sets(st.integers(0, r - 1), max_size=3))) for _ in range(q)]
    return m, gt, draw(st.integers(1, r + 1))


@HYP
@given(outcome_case())
def test_top_k_outcomes_equal_the_sql_outcomes(tmp_path_factory, case):
    """Top-K ingest computes outcomes in numpy from the full matrix; full ingest runs
    sql/outcomes/outcomes.sql over every stored row: the two must agree exactly (R = 1 included)."""
    m, gt, k = case
    base = tmp_path_factory.mktemp("out")
    sql = "SELECT * EXCLUDE (dataset) FROM outcomes ORDER BY technique, query_id"
    with Engine(topk_lake(base / "full", "d", {"a": m}, gt, None).root) as a, \
            Engine(topk_lake(base / "top", "d", {"a": m}, gt, k).root) as b:
        assert a.query(sql).equals(b.query(sql))
