"""Sequence matching (docs/methods.md §13): seq_S from SQL against a direct numpy implementation,
the stored technique <T>_seq<L> against an ingest of the same matrix, and every refusal.

The reference `direct` is the formula written out cell by cell (no shifting tricks); the
bench's numpy twin (bench/ref_numpy.py `seq_scores_shifted`, shifted-array sums) is checked
against it too.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import VPRBENCH, build_lake, require_shared
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bench.ref_numpy import seq_normalised, seq_scores_shifted
from vpr_analytics.analytics import sequence
from vpr_analytics.cli.main import main
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError
from vpr_analytics.ingest.core import TechniqueMatrix, ingest
from vpr_analytics.ingest.ground_truth import GroundTruth
from vpr_analytics.ingest.top_k import outcomes_table, score_stats_table
from vpr_analytics.lake import Lake
from vpr_analytics.runs.sequence import run_seqmatch, run_sweep
from vpr_analytics.settings import SeqMatchSettings


def direct(s: np.ndarray, length: int, velocities: list[float], how: str) -> np.ndarray:
    """seq_S[q, r] = max over v of the mean over valid k in [-h, h] of N[q + k, r + floor(v k + 0.5)]."""
    n = seq_normalised(s, how)  # per query; checked on its own by the hand-worked minmax and zscore cases
    q_n, r_n = n.shape
    h = (length - 1) // 2
    out = np.full((q_n, r_n), -np.inf)
    for q in range(q_n):
        for r in range(r_n):
            for v in velocities:
                terms = [n[q + k, r + math.floor(v * k + 0.5)] for k in range(-h, h + 1)
                         if 0 <= q + k < q_n and 0 <= r + math.floor(v * k + 0.5) < r_n]
                if terms:
                    out[q, r] = max(out[q, r], sum(terms) / len(terms))
    return out


def lake_of(root, matrices: dict[str, np.ndarray], tolerance: int = 1) -> Lake:
    q, r = next(iter(matrices.values())).shape
    return build_lake(root, "seq", matrices, GroundTruth.tolerance(q, r, tolerance))


def computed(lake: Lake, technique: str, length: int, velocities: list[float], how: str,
             block_cells: int = sequence.BLOCK_CELLS) -> np.ndarray:
    with Engine(lake.root) as eng:
        src = sequence.check_sequence_source(eng, "seq", technique)
        return sequence.seq_matrix(eng, src, length, velocities, how, block_cells=block_cells)


def assert_matches(got: np.ndarray, want: np.ndarray) -> None:
    """Exact to 1e-6 (relative to the values' scale) and the same top-1 (first maximum) on every query."""
    assert np.isfinite(want).all()
    scale = max(1.0, float(np.abs(want).max()))
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6 * scale)
    # the stored float32 values' top-1 is the reference's top-1 unless two refs lie within float32 rounding
    ref_top = want.argmax(axis=1)
    got_top = got.argmax(axis=1)
    rows = np.arange(want.shape[0])
    gap = want[rows, ref_top][:, None] - want
    gap[rows, ref_top] = np.inf
    clear = gap.min(axis=1) > 1e-6 * scale
    assert (got_top[clear] == ref_top[clear]).all()
    assert np.allclose(want[rows, got_top], want[rows, ref_top], atol=1e-6 * scale)


# --- hand-worked ----------------------------------------------------------------------------------

S3 = np.array([[1, 2, 3], [4, 5, 6], [7, 8, 9]], dtype=np.float32)


def test_hand_worked_velocity_one(tmp_path):
    lake = lake_of(tmp_path / "l", {"t": S3})
    got = computed(lake, "t", 3, [1.0], "none")
    # L = 3, h = 1, v = 1: terms (q-1, r-1), (q, r), (q+1, r+1) where inside the 3 x 3 matrix
    # [0,0] = (1 + 5) / 2 = 3        (k = -1 is outside)
    # [1,1] = (1 + 5 + 9) / 3 = 5
    # [1,0] = (4 + 8) / 2 = 6        (k = -1 gives ref -1)
    # [2,0] = 7                      (k = -1: ref -1; k = 1: query 3)
    # [0,2] = 3                      (k = 1: ref 3)
    assert got[0, 0] == 3 and got[1, 1] == 5 and got[1, 0] == 6 and got[2, 0] == 7 and got[0, 2] == 3
    assert_matches(got, direct(S3, 3, [1.0], "none"))


def test_hand_worked_slow_and_fast_velocities(tmp_path):
    lake = lake_of(tmp_path / "l", {"t": S3})
    # v = 0.5: o(-1) = floor(-0.5 + 0.5) = 0, o(1) = floor(0.5 + 0.5) = 1 (rounding half up)
    # [1,1] = (S[0,1] + S[1,1] + S[2,2]) / 3 = (2 + 5 + 9) / 3 = 16/3
    slow = computed(lake, "t", 3, [0.5], "none")
    assert slow[1, 1] == pytest.approx(16 / 3, abs=1e-6)
    # v = 2: o(-1) = floor(-1.5) = -2, o(1) = floor(2.5) = 2; [1,1]: refs -1 and 3 are outside -> 5
    # [1,0] = (S[1,0] + S[2,2]) / 2 = (4 + 9) / 2 = 6.5
    fast = computed(lake, "t", 3, [2.0], "none")
    assert fast[1, 1] == 5 and fast[1, 0] == 6.5
    # both: the max of the two means per cell; [1,1] = max(16/3, 5) = 16/3
    both = computed(lake, "t", 3, [0.5, 2.0], "none")
    np.testing.assert_allclose(both, np.maximum(slow, fast), atol=1e-6)


def test_minmax_and_constant_rows(tmp_path):
    s = np.array([[0, 2, 4], [3, 3, 3], [1, 0, 0]], dtype=np.float32)
    lake = lake_of(tmp_path / "l", {"t": s})
    # minmax rows: [0, .5, 1], [0, 0, 0] (constant -> 0), [1, 0, 0]; L = 1 is the normalised matrix
    np.testing.assert_allclose(computed(lake, "t", 1, [1.0], "minmax"), [[0, .5, 1], [0, 0, 0], [1, 0, 0]])
    z = computed(lake, "t", 1, [1.0], "zscore")
    assert (z[1] == 0).all()  # a constant vector becomes 0 under zscore too
    assert_matches(computed(lake, "t", 3, [1.0, 1.5], "zscore"), direct(s, 3, [1.0, 1.5], "zscore"))


# --- random matrices ------------------------------------------------------------------------------

VELOCITIES = [0.5, 0.8, 1.0, 1.2, 1.5, 2.0, 3.0]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(q=st.integers(1, 9), r=st.integers(1, 9), length=st.sampled_from([1, 3, 5, 7, 9, 11]),
       velocities=st.lists(st.sampled_from(VELOCITIES), min_size=1, max_size=3, unique=True),
       how=st.sampled_from(["minmax", "zscore", "none"]), seed=st.integers(0, 2**16),
       grid=st.booleans(), block=st.integers(1, 40))
def test_random_matrices_match_numpy(tmp_path_factory, q, r, length, velocities, how, seed, grid, block):
    rng = np.random.default_rng(seed)
    s = rng.integers(0, 4, size=(q, r)) / 4 if grid else rng.normal(size=(q, r)) * 3
    s = s.astype(np.float32)
    lake = lake_of(tmp_path_factory.mktemp("seq") / "l", {"t": s})
    want = direct(s, length, velocities, how)
    got = computed(lake, "t", length, velocities, how, block_cells=block)  # blocks of queries of any size
    assert_matches(got, want)
    np.testing.assert_allclose(seq_scores_shifted(s, length, velocities, how), want, atol=1e-9)


def test_edges_are_means_of_fewer_terms(tmp_path):
    rng = np.random.default_rng(5)
    s = rng.random((12, 15)).astype(np.float32)
    lake = lake_of(tmp_path / "l", {"t": s})
    got = computed(lake, "t", 7, [1.0], "none")
    n = s.astype(np.float64)
    # the first query (h = 3): k = 0..3 only; the last: k = -3..0 only
    assert got[0, 0] == pytest.approx(np.mean([n[k, k] for k in range(4)]), abs=1e-6)
    assert got[11, 14] == pytest.approx(np.mean([n[11 + k, 14 + k] for k in range(-3, 1)]), abs=1e-6)
    assert_matches(got, direct(s, 7, [1.0], "none"))


def test_corridor_matches_numpy(real_lake):
    with Engine(real_lake.root) as eng:
        s = eng.query("SELECT similarity FROM scores WHERE dataset = 'corridor' AND technique = 'hog' "
                      "ORDER BY query_id, ref_id")["similarity"].to_numpy().reshape(111, 111)
        src = sequence.check_sequence_source(eng, "corridor", "hog")
        for length, velocities, how in ((5, [1.0], "minmax"), (5, [0.8, 1.0, 1.2], "minmax"),
                                        (11, [0.8, 1.25], "zscore"), (21, [1.0, 2.0], "none")):
            got = sequence.seq_matrix(eng, src, length, velocities, how)
            assert_matches(got, direct(s, length, velocities, how))


# --- the stored technique -------------------------------------------------------------------------

def synthetic_lake(root, q: int = 30, r: int = 34) -> tuple[Lake, dict[str, np.ndarray]]:
    rng = np.random.default_rng(11)
    mats = {}
    for t in ("hog", "sad"):
        m = rng.random((q, r))
        m[np.arange(q), np.arange(q)] += 0.3
        mats[t] = m.astype(np.float32)
    return lake_of(root, mats, tolerance=1), mats


def stored(lake: Lake, table: str, technique: str, order: str) -> list[dict]:
    with Engine(lake.root) as eng:
        return eng.query(f"SELECT * EXCLUDE (dataset, technique) FROM {table} WHERE dataset = 'seq' "
                         f"AND technique = $t ORDER BY {order}", {"t": technique}).to_dicts()


def test_stored_like_an_ingest(tmp_path):
    lake, mats = synthetic_lake(tmp_path / "l")
    s = SeqMatchSettings(length="5,3", velocities="0.8,1,1.2", normalise="zscore")
    before = lake.manifest().version
    with Engine(lake.root) as eng:
        run = run_seqmatch(eng, lake, "seq", ["hog", "sad"], s, progress=False)
    assert lake.manifest().version == before + 1  # one transaction for the four techniques
    assert run.report.techniques == ["hog_seq5", "hog_seq3", "sad_seq5", "sad_seq3"]
    # the same matrices ingested as plain techniques give the same rows in every table
    twin = Lake(tmp_path / "twin")
    gt = GroundTruth.tolerance(30, 34, 1)
    want = {f"{t}_seq{n}": direct(m, n, [0.8, 1.0, 1.2], "zscore").astype(np.float32)
            for t, m in mats.items() for n in (5, 3)}
    ingest(twin, "seq", gt, [TechniqueMatrix(k, v, "x", "x") for k, v in want.items()], source="x", progress=False)
    for name, m in want.items():
        got = np.array([row["similarity"] for row in stored(lake, "scores", name, "query_id, ref_id")]).reshape(m.shape)
        assert_matches(got, m.astype(np.float64))
        # score_stats through the ingest's own function, of the very matrix stored
        assert stored(lake, "score_stats", name, "query_id") == score_stats_table(got.astype(np.float32)).to_pylist()
        assert _close_rows(stored(lake, "score_stats", name, "query_id"), stored(twin, "score_stats", name, "query_id"))
        assert _close_rows(stored(lake, "outcomes", name, "query_id"),
                           outcomes_table(got, gt.query_ids, gt.ref_ids).to_pylist())
    row = stored(lake, "techniques", "hog_seq5", "name")[0]
    assert row["source"] == "seqmatch hog" and row["top_k"] is None and row["name"] == "hog_seq5"
    assert json.loads(row["params"]) == {"length": 5, "method": "sequence matching (docs/methods.md §13)",
                                         "normalise": "zscore", "source_technique": "hog",
                                         "velocities": [0.8, 1.0, 1.2]}
    # summary: R@1 of each sequence technique against its source's, from the stored outcomes
    assert run.summary["sequence_technique"].to_list() == list(want)
    hog_r1 = float(np.mean(outcomes_table(mats["hog"], gt.query_ids, gt.ref_ids).column("correct").to_numpy(
        zero_copy_only=False)))
    assert run.summary["single_frame_r_at_1"][0] == pytest.approx(hog_r1)


def _close_rows(a: list[dict], b: list[dict]) -> bool:
    if len(a) != len(b):
        return False
    for x, y in zip(a, b, strict=True):
        for key, value in y.items():
            if isinstance(value, float):
                if not math.isclose(x[key], value, rel_tol=1e-6, abs_tol=1e-7):
                    return False
            elif x[key] != value:
                return False
    return True


def test_sweep_stores_nothing_and_agrees_with_storing(tmp_path):
    lake, _ = synthetic_lake(tmp_path / "l")
    s = SeqMatchSettings(length="1,5,9")
    before = lake.manifest().version
    with Engine(lake.root) as eng:
        sweep = run_sweep(eng, lake, "seq", ["hog"], s)
    assert lake.manifest().version == before
    assert sweep["length"].to_list() == [1, 5, 9]
    assert sweep["delta"][0] == 0  # L = 1 under minmax ranks as the technique itself
    with Engine(lake.root) as eng:
        run = run_seqmatch(eng, lake, "seq", ["hog"], s, progress=False)
    assert run.summary["r_at_1"].to_list() == sweep["r_at_1"].to_list()


def test_refusals(tmp_path):
    lake, mats = synthetic_lake(tmp_path / "l")
    rng = np.random.default_rng(2)
    with Engine(lake.root) as eng:
        run_seqmatch(eng, lake, "seq", ["hog"], progress=False)
    version = lake.manifest().version
    with Engine(lake.root) as eng, pytest.raises(VprError, match="already holds technique hog_seq5; pass --replace"):
        run_seqmatch(eng, lake, "seq", ["hog"], progress=False)
    assert lake.manifest().version == version
    with Engine(lake.root) as eng:
        again = run_seqmatch(eng, lake, "seq", ["hog"], SeqMatchSettings(normalise="none"), replace=True,
                             progress=False)
    assert again.report.replaced == ["hog_seq5"]
    assert json.loads(stored(lake, "techniques", "hog_seq5", "name")[0]["params"])["normalise"] == "none"
    # top-K storage: refused unless K = R
    top = Lake(tmp_path / "top")
    gt = GroundTruth.tolerance(30, 34, 1)
    ingest(top, "seq", gt, [TechniqueMatrix("k5", mats["hog"], "x", "x")], source="x", top_k=5, progress=False)
    ingest(top, "seq", gt, [TechniqueMatrix("kall", mats["sad"], "x", "x")], source="x", top_k=34,
           replace_dataset=False, progress=False)
    with Engine(top.root) as eng:
        with pytest.raises(VprError, match="stored top-K .K = 5 of 34.*needs the full matrix"):
            run_seqmatch(eng, top, "seq", ["k5"], progress=False)
        run_seqmatch(eng, top, "seq", ["kall"], progress=False)
    # a GT that says nothing of traversal order
    gt_lists = [[int(x)] for x in rng.integers(0, 34, size=30)]
    other = build_lake(tmp_path / "other", "seq", {"hog": mats["hog"]}, gt_lists)
    with Engine(other.root) as eng, pytest.raises(VprError, match="neither frame-aligned nor built from positions"):
        run_seqmatch(eng, other, "seq", ["hog"], progress=False)


# --- the command ----------------------------------------------------------------------------------

def vpr(lake: Lake, *args: str) -> None:
    main(["--lake", str(lake.root), *args])


@pytest.mark.parametrize(("args", "message"), [
    (["--length", "4"], "Error: --length: 4 is even"),
    (["--length", "0"], "Error: --length: 0 is less than 1"),
    (["--length", "-3"], "Error: --length: -3 is less than 1"),
    (["--length", "five"], "Error: --length: 'five' is not a whole number"),
    (["--length", "5,,7"], "Error: --length: expected odd whole numbers separated by commas"),
    (["--length", "5,5"], "Error: --length: 5 is given more than once"),
    (["--length", "2.5"], "Error: --length: '2.5' is not a whole number"),
    (["--velocities", "0"], "Error: --velocities: 0 is not > 0"),
    (["--velocities", "1,-1"], "Error: --velocities: -1 is not > 0"),
    (["--velocities", "fast"], "Error: --velocities: 'fast' is not a number"),
    (["--velocities", "1,inf"], "Error: --velocities: 'inf' is not a finite number"),
    (["--velocities", "nan"], "Error: --velocities: 'nan' is not a finite number"),
    (["-t", "nope"], "Error: unknown technique 'nope'"),
    (["-t", "hog,hog"], "Error: --techniques: hog is given more than once"),
])
def test_bad_options_leave_the_lake_unchanged(tmp_path, capsys, args, message):
    lake, _ = synthetic_lake(tmp_path / "l")
    version = lake.manifest().version
    base = ["seqmatch", "-d", "seq"] + ([] if "-t" in args else ["-t", "hog"])
    with pytest.raises(SystemExit) as exit_info:
        vpr(lake, *base, *args)
    assert exit_info.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(message), err
    assert lake.manifest().version == version


def test_command_then_metrics(tmp_path, capsys):
    lake, _ = synthetic_lake(tmp_path / "l")
    vpr(lake, "seqmatch", "-d", "seq", "-t", "hog", "-t", "sad", "--length", "5,11", "--format", "csv")
    out = capsys.readouterr().out
    assert out.splitlines()[0] == "technique,length,sequence_technique,n_queries,n_correct,r_at_1," \
                                  "single_frame_r_at_1,delta"
    vpr(lake, "metrics", "-d", "seq", "--format", "csv")
    techniques = [line.split(",")[0] for line in capsys.readouterr().out.splitlines()[1:]]
    assert {"hog_seq5", "hog_seq11", "sad_seq5", "sad_seq11"} <= set(techniques)
    vpr(lake, "lake", "check", "--outcomes")  # the stored outcomes are those of the stored scores
    assert capsys.readouterr().out.startswith("ok")
    vpr(lake, "seqmatch", "-d", "seq", "-t", "hog", "--sweep", "--length", "1,3", "--format", "csv")
    assert len(capsys.readouterr().out.splitlines()) == 3


def test_real_corridor_contract(real_lake, tmp_path, capsys):
    require_shared(VPRBENCH)
    import shutil

    root = tmp_path / "lake"
    shutil.copytree(real_lake.root, root)
    main(["--lake", str(root), "seqmatch", "--dataset", "corridor", "--techniques", "hog", "--length", "5"])
    capsys.readouterr()
    main(["--lake", str(root), "metrics", "--dataset", "corridor", "--format", "csv"])
    assert "hog_seq5" in [line.split(",")[0] for line in capsys.readouterr().out.splitlines()]


def test_results_kept_when_adding_or_rerunning_dropped_when_a_technique_changes(tmp_path, capsys):
    lake, _ = synthetic_lake(tmp_path / "l")
    vpr(lake, "metrics", "-d", "seq")
    assert lake.has_partition("technique_metrics", dataset="seq")
    vpr(lake, "seqmatch", "-d", "seq", "-t", "hog")  # a new technique: no stored result includes it
    assert lake.has_partition("technique_metrics", dataset="seq")
    vpr(lake, "seqmatch", "-d", "seq", "-t", "hog", "--replace")  # the very same matrix again
    assert lake.has_partition("technique_metrics", dataset="seq")
    capsys.readouterr()
    vpr(lake, "seqmatch", "-d", "seq", "-t", "hog", "--replace", "--length", "5", "--normalise", "none")
    assert "results of seq were dropped" in capsys.readouterr().err
    assert not lake.has_partition("technique_metrics", dataset="seq")


def test_report_sequences_section_from_stored_results(tmp_path, capsys):
    from vpr_analytics.report.build import write_report
    from vpr_analytics.report.data import ReportData
    from vpr_analytics.report.sections import sequences

    lake, _ = synthetic_lake(tmp_path / "l")
    vpr(lake, "metrics", "-d", "seq")
    with Engine(lake.root) as eng:
        assert "sequences" not in write_report(eng, lake, ["seq"], tmp_path / "none.html").sections
    vpr(lake, "seqmatch", "-d", "seq", "-t", "hog,sad", "--length", "3,7")
    vpr(lake, "metrics", "-d", "seq")
    vpr(lake, "complementarity", "-d", "seq")
    vpr(lake, "vote", "-d", "seq", "-t", "hog_seq7,sad_seq7,hog_seq3", "--scheme", "plurality,borda")
    capsys.readouterr()
    with Engine(lake.root) as eng:
        result = write_report(eng, lake, ["seq"], tmp_path / "r.html")
        assert "sequences" in result.sections and not [n for n in result.notes if "metrics" in n]
        data = ReportData(eng, lake, ["seq"])
        title, table = sequences.lengths_table(data, ["seq"])
        metrics = eng.query("SELECT technique, accuracy FROM technique_metrics WHERE dataset = 'seq' "
                            "AND recall_base = 'all'")
    acc = dict(metrics.rows())
    assert table["technique"].to_list() == ["hog_seq3", "hog_seq7", "sad_seq3", "sad_seq7"]
    for row in table.iter_rows(named=True):
        assert row["r_at_1"] == acc[row["technique"]] and row["single_r_at_1"] == acc[row["source_technique"]]
    text = (tmp_path / "r.html").read_text()
    for title in ("R@1 against sequence length on seq", "A technique and its sequence versions on seq",
                  "Voting among sequence techniques on seq"):
        assert title in text


@pytest.mark.spark
@pytest.mark.parametrize("how", ["minmax", "zscore", "none"])
def test_spark_gives_the_same_bits(tmp_path, engine_pair, how):
    """The two statistics on Spark (sqlglot's transpilation of the DuckDB files) against DuckDB:
    the integer sums make every cell bit-identical, edges and velocities other than 1 included."""
    rng = np.random.default_rng(4)
    s = (rng.normal(size=(13, 11)) * 5).astype(np.float32)
    lake = lake_of(tmp_path / "l", {"t": s})
    duck, spark = engine_pair(lake)
    offsets = sequence.offsets_frame(5, [0.5, 1.0, 1.7])
    got = []
    for eng in (duck, spark):
        src = sequence.check_sequence_source(eng, "seq", "t")
        got.append(sequence.seq_block(eng, src, offsets, 5, how, 2, 11).sort("query_id", "ref_id"))
    assert got[0].schema == got[1].schema and got[0].equals(got[1])
    want = direct(s, 5, [0.5, 1.0, 1.7], how)[2:11]
    np.testing.assert_allclose(got[1]["similarity"].to_numpy().reshape(9, 11), want, atol=1e-9 * max(1, np.abs(want).max()))
