"""Complementarity (SPEC 2): hand-worked 2x2, SQL statistics vs the numpy reference, invariants, CLI."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from reference import complementarity as ref

from vpr_analytics.analytics import complementarity as comp
from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError
from vpr_analytics.lake import Lake

STATS = ["both_correct", "primary_only", "secondary_only", "both_wrong", "n_queries",
         "complementarity", "mape", "jaccard_overlap", "jaccard_distance", "jaccard_undefined"]


def one_hot(matches: list[int], n_refs: int) -> np.ndarray:
    """A similarity matrix whose top-1 match of query q is matches[q]."""
    m = np.zeros((len(matches), n_refs), dtype=np.float32)
    m[np.arange(len(matches)), matches] = 1.0
    return m


def write_outcomes(root: Path, dataset: str, correct: np.ndarray, matches: np.ndarray, names: list[str]) -> Lake:
    """A lake holding only the outcomes table of `dataset` (columns of correct/matches = names)."""
    lake = Lake(root)
    q, n = correct.shape
    frame = pl.DataFrame({
        "dataset": [dataset] * (q * n),
        "technique": np.repeat(np.array(names), q),
        "query_id": np.tile(np.arange(q, dtype=np.int32), n),
        "top1_ref_id": matches.T.reshape(-1).astype(np.int32),
        "top1_score": np.ones(q * n, dtype=np.float32),
        "top2_score": np.zeros(q * n, dtype=np.float32),
        "correct": correct.T.reshape(-1),
        "first_correct_rank": np.where(correct.T.reshape(-1), 1, 2).astype(np.int32),
    })
    with lake.transaction() as tx:
        tx.replace("outcomes", dataset=dataset)
        tx.write("outcomes", frame)
    return lake


def outcome_matrices(max_q: int = 12, max_n: int = 4):
    """(correct Q x n bool, matches Q x n int in 0..3: ties in proposals are common)."""
    return st.tuples(st.integers(1, max_q), st.integers(2, max_n)).flatmap(
        lambda s: st.tuples(arrays(bool, s), arrays(np.int32, s, elements=st.integers(0, 3)))
    )


def assert_row_matches(row: dict, want: dict) -> None:
    for key in STATS:
        got, exp = row[key], want[key]
        if isinstance(exp, float) and math.isnan(exp):
            assert math.isnan(got), (key, row)
        elif isinstance(exp, float):
            assert got == pytest.approx(exp, abs=1e-12), (key, row)
        else:
            assert got == exp, (key, row)


# ---- hand-worked ---------------------------------------------------------------------------

def test_hand_worked_two_by_two(make_lake):
    # GT: query q matches ref q (5 queries, 5 refs).
    # A proposes [0, 1, 2, 0, 1] -> right on q0, q1, q2; wrong on q3, q4.
    # B proposes [0, 0, 0, 3, 1] -> right on q0, q3;     wrong on q1, q2, q4.
    # primary A, secondary B: X = {q0} = 1, W = {q1, q2} = 2, T = {q3} = 1, F = {q4} = 1, Y = 5
    #   C_BA = T / (T + F) = 1 / 2;  MAPE = (T + W + X) / Y = 4 / 5
    # primary B, secondary A: X = 1, W = {q3} = 1, T = {q1, q2} = 2, F = 1
    #   C_AB = 2 / 3;  MAPE = 4 / 5
    # proposals agree on q0 (ref 0) and q4 (ref 1): N_AB = 2, N_A = N_B = 5, J = 2 / (5 + 5 - 2) = 0.25
    lake = make_lake("toy", {"a": one_hot([0, 1, 2, 0, 1], 5), "b": one_hot([0, 0, 0, 3, 1], 5)},
                     [[0], [1], [2], [3], [4]])
    with Engine(lake.root) as eng:
        t = comp.pair_table(eng, "toy")
    rows = {(r["primary"], r["secondary"]): r for r in t.iter_rows(named=True)}
    ab, ba = rows[("a", "b")], rows[("b", "a")]
    assert (ab["both_correct"], ab["primary_only"], ab["secondary_only"], ab["both_wrong"]) == (1, 2, 1, 1)
    assert ab["complementarity"] == pytest.approx(0.5)
    assert ab["mape"] == pytest.approx(0.8)
    assert (ba["both_correct"], ba["primary_only"], ba["secondary_only"], ba["both_wrong"]) == (1, 1, 2, 1)
    assert ba["complementarity"] == pytest.approx(2 / 3)
    assert ab["jaccard_overlap"] == ba["jaccard_overlap"] == pytest.approx(0.25)
    assert ab["jaccard_distance"] == pytest.approx(0.75)
    assert not ab["jaccard_undefined"]


def test_self_complementarity_through_a_duplicated_technique(make_lake):
    # "a" and its copy "a2" agree everywhere: T = 0, so C = 0 / F = 0 while a is ever wrong;
    # "p" (perfect) and its copy "p2": M = T + F = 0 -> C is NaN; MAPE = accuracy; J = 1.
    a = one_hot([0, 1, 0, 0], 4)  # right on q0, q1 only
    p = one_hot([0, 1, 2, 3], 4)
    lake = make_lake("dup", {"a": a, "a2": a.copy(), "p": p, "p2": p.copy()}, [[0], [1], [2], [3]])
    with Engine(lake.root) as eng:
        t = comp.pair_table(eng, "dup")
    rows = {(r["primary"], r["secondary"]): r for r in t.iter_rows(named=True)}
    assert rows[("a", "a2")]["complementarity"] == 0.0
    assert rows[("a", "a2")]["mape"] == pytest.approx(0.5)
    assert rows[("a", "a2")]["jaccard_overlap"] == 1.0
    assert math.isnan(rows[("p", "p2")]["complementarity"])
    assert rows[("p", "p2")]["mape"] == 1.0
    assert math.isnan(rows[("p", "a")]["complementarity"])  # p never wrong, whatever the secondary
    assert rows[("a", "p")]["complementarity"] == 1.0  # p is right on every query a gets wrong


# ---- SQL vs reference, invariants ----------------------------------------------------------

@settings(max_examples=30, deadline=None)
@given(outcome_matrices())
def test_pair_statistics_match_reference(data):
    correct, matches = data
    names = [f"t{j}" for j in range(correct.shape[1])]
    with tempfile.TemporaryDirectory() as tmp:
        lake = write_outcomes(Path(tmp), "d", correct, matches, names)
        with Engine(lake.root) as eng:
            table = comp.pair_table(eng, "d")
    want = ref.all_pairs(correct, matches, names)
    assert table.height == len(want) == len(names) * (len(names) - 1)
    assert table.columns == comp.RESULT_COLUMNS
    for row in table.iter_rows(named=True):
        assert_row_matches(row, want[(row["primary"], row["secondary"])])


@settings(max_examples=30, deadline=None)
@given(outcome_matrices())
def test_invariants(data):
    correct, matches = data
    names = [f"t{j}" for j in range(correct.shape[1])]
    # a duplicated column: self-complementarity through the function
    correct = np.column_stack([correct, correct[:, 0]])
    matches = np.column_stack([matches, matches[:, 0]])
    names.append("t0copy")
    acc = dict(zip(names, correct.mean(axis=0), strict=True))
    with tempfile.TemporaryDirectory() as tmp:
        lake = write_outcomes(Path(tmp), "d", correct, matches, names)
        with Engine(lake.root) as eng:
            table = comp.pair_table(eng, "d")
    for r in table.iter_rows(named=True):
        a, b = r["primary"], r["secondary"]
        assert max(acc[a], acc[b]) - 1e-12 <= r["mape"] <= 1.0
        assert r["both_correct"] + r["primary_only"] + r["secondary_only"] + r["both_wrong"] == r["n_queries"]
        if acc[a] == 1.0:
            assert math.isnan(r["complementarity"])
        else:
            assert 0.0 <= r["complementarity"] <= 1.0
        assert 0.0 <= r["jaccard_overlap"] <= 1.0
        assert r["jaccard_overlap"] + r["jaccard_distance"] == pytest.approx(1.0)
    selfpair = table.filter((pl.col("primary") == "t0") & (pl.col("secondary") == "t0copy")).row(0, named=True)
    if acc["t0"] == 1.0:
        assert math.isnan(selfpair["complementarity"])
    else:
        assert selfpair["complementarity"] == 0.0
    assert selfpair["jaccard_overlap"] == 1.0
    assert selfpair["mape"] == pytest.approx(acc["t0"])


@settings(max_examples=30, deadline=None)
@given(st.lists(outcome_matrices(max_q=8, max_n=4), min_size=1, max_size=3), st.data())
def test_bounds_match_reference(per_dataset, data):
    # each dataset holds a random subset (>= 2) of the technique pool t0..t3
    pool = ["t0", "t1", "t2", "t3"]
    with tempfile.TemporaryDirectory() as tmp:
        values: dict[tuple[str, str], list[float]] = {}
        present: dict[str, list[str]] = {}
        for i, (correct, matches) in enumerate(per_dataset):
            n = correct.shape[1]
            names = sorted(data.draw(st.permutations(pool))[:n])
            present[f"d{i}"] = names
            write_outcomes(Path(tmp), f"d{i}", correct, matches, names)
            for key, stats in ref.all_pairs(correct, matches, names).items():
                values.setdefault(key, []).append(stats["complementarity"])
        with Engine(tmp) as eng:
            result = comp.bounds(eng, sorted(present))
    table = result.table
    assert table.columns == [*comp.BOUNDS_COLUMNS, "n_defined"]
    assert table.height == len(values)
    for r in table.iter_rows(named=True):
        vals = values[(r["primary"], r["secondary"])]
        assert r["n_datasets"] == len(vals)
        assert r["n_defined"] == sum(not math.isnan(v) for v in vals)
        for got, exp in zip((r["lower"], r["median"], r["upper"]), ref.bounds(vals), strict=True):
            assert (math.isnan(got) and math.isnan(exp)) or got == pytest.approx(exp)
        if r["n_defined"]:
            assert 0.0 <= r["lower"] <= r["median"] <= r["upper"] <= 1.0
    used = {t for ts in present.values() for t in ts}
    for t in used:
        absent = [d for d, ts in present.items() if t not in ts]
        assert result.missing.get(t, []) == absent


# ---- errors --------------------------------------------------------------------------------

def test_unknown_and_too_few_techniques(make_lake):
    lake = make_lake("solo", {"a": one_hot([0, 1], 2)}, [[0], [1]])
    with Engine(lake.root) as eng:
        with pytest.raises(VprError, match="at least two techniques, dataset solo gives 1: a"):
            comp.pair_table(eng, "solo")
        with pytest.raises(VprError, match="unknown technique.*zzz.*it has: a"):
            comp.pair_table(eng, "solo", ["a", "zzz"])
        with pytest.raises(VprError, match="no dataset among solo has two"):
            comp.bounds(eng, ["solo"])


# ---- CLI -----------------------------------------------------------------------------------

@pytest.fixture
def toy_lake(tmp_path) -> Path:
    # three techniques on 4 queries (GT q -> q); "c" only in the second dataset
    correct1 = np.array([[1, 0], [1, 1], [0, 1], [0, 0]], dtype=bool)
    matches1 = np.array([[0, 3], [1, 1], [0, 2], [1, 0]], dtype=np.int32)
    write_outcomes(tmp_path / "lake", "one", correct1, matches1, ["a", "b"])
    correct2 = np.array([[1, 0, 1], [0, 1, 1], [0, 0, 1], [1, 1, 0]], dtype=bool)
    matches2 = np.array([[0, 1, 0], [2, 1, 1], [0, 0, 2], [3, 3, 0]], dtype=np.int32)
    write_outcomes(tmp_path / "lake", "two", correct2, matches2, ["a", "b", "c"])
    # datasets partitions so require_dataset and require_techniques see them
    from datetime import UTC, datetime

    import pyarrow as pa

    lake = Lake(tmp_path / "lake")
    with lake.transaction() as tx:
        for ds, techs in (("one", ["a", "b"]), ("two", ["a", "b", "c"])):
            tx.write("datasets", pa.Table.from_pylist([{"dataset": ds, "n_queries": 4, "n_refs": 4, "source": "t",
                                                          "gt_kind": "test", "ingested_at": datetime.now(UTC)}]))
            tx.write("techniques", pa.Table.from_pylist([
                {"dataset": ds, "technique": t, "source": "t", "descriptor": "t", "encode_seconds": None,
                 "match_seconds": None, "params": "{}"} for t in techs]))
    return tmp_path / "lake"


def run(lake: Path, *args: str):
    return CliRunner().invoke(cli, ["--lake", str(lake), *args])


def test_cli_columns_rows_and_result_table(toy_lake):
    res = run(toy_lake, "complementarity", "--dataset", "two", "--format", "csv")
    assert res.exit_code == 0, res.output
    lines = res.stdout.strip().splitlines()
    assert lines[0] == ",".join(comp.CLI_COLUMNS)
    assert len(lines) == 1 + 6
    # a (primary) vs c: a wrong on q1, q2; c right on both -> T = 2, F = 0, C = 1
    assert "two,a,c,1,1,2,0,1.0,1.0," in res.stdout
    with Engine(toy_lake) as eng:
        stored = eng.query("SELECT * FROM complementarity_pairs WHERE dataset = 'two'")
    assert stored.height == 6 and set(stored.columns) == set(comp.RESULT_COLUMNS)


def test_cli_primary_and_technique_filters(toy_lake):
    res = run(toy_lake, "complementarity", "-d", "two", "--primary", "b", "--format", "csv")
    assert res.exit_code == 0, res.output
    body = res.stdout.strip().splitlines()[1:]
    assert [line.split(",")[1:3] for line in body] == [["b", "a"], ["b", "c"]]
    res = run(toy_lake, "complementarity", "-d", "two", "--technique", "a,c", "--format", "csv")
    assert len(res.stdout.strip().splitlines()) == 3
    with Engine(toy_lake) as eng:  # the stored table still holds every pair
        assert eng.query("SELECT count(*) AS n FROM complementarity_pairs")["n"][0] == 6


def test_cli_bounds_notes_missing_technique(toy_lake):
    res = run(toy_lake, "complementarity", "bounds", "--dataset", "one", "--dataset", "two", "--format", "csv")
    assert res.exit_code == 0, res.output
    lines = res.stdout.strip().splitlines()
    assert lines[0] == "primary,secondary,n_datasets,lower,median,upper"
    assert len(lines) == 1 + 6
    assert "a,b,2," in res.stdout and "a,c,1," in res.stdout
    assert "technique c is missing from dataset(s) one" in res.stderr


ERRORS = [
    (["complementarity", "--dataset", "nope"], "unknown dataset 'nope'"),
    (["complementarity", "--dataset", "two", "--technique", "zzz"], "unknown technique 'zzz'"),
    (["complementarity", "--dataset", "two", "--technique", "a"], "at least two techniques"),
    (["complementarity", "--dataset", "two", "--primary", "zzz"], "unknown technique 'zzz'"),
    (["complementarity"], "needs --dataset"),
    (["complementarity", "bounds", "--dataset", "one", "--dataset", "nope"], "unknown dataset 'nope'"),
    (["complementarity", "bounds", "-d", "one", "-d", "two", "-t", "zzz"], "in none of the datasets"),
]


@pytest.mark.parametrize(("args", "message"), ERRORS)
def test_cli_errors_are_one_line(toy_lake, capsys, args, message):
    from vpr_analytics.cli.main import main

    with pytest.raises(SystemExit) as exit_info:
        main(["--lake", str(toy_lake), *args])
    assert exit_info.value.code == 1
    err = capsys.readouterr().err
    assert err.startswith("Error: ") and message in err and "Traceback" not in err


def test_bounds_leave_out_undefined_values(tmp_path):
    # d1: a never wrong -> C(b, a) is NaN there; d2: a wrong on q1, q2, b right on q1 only -> C = 1/2
    # bounds of (a, b) use d2 alone: lower = median = upper = 0.5, n_datasets = 2
    both = np.array([[1, 1], [1, 0]], dtype=bool)
    write_outcomes(tmp_path, "d1", both, np.zeros((2, 2), np.int32), ["a", "b"])
    second = np.array([[1, 0], [0, 1], [0, 0]], dtype=bool)
    write_outcomes(tmp_path, "d2", second, np.zeros((3, 2), np.int32), ["a", "b"])
    with Engine(tmp_path) as eng:
        result = comp.bounds(eng, ["d1", "d2"])
    row = result.table.filter(pl.col("primary") == "a").row(0, named=True)
    assert (row["n_datasets"], row["n_defined"], row["lower"], row["median"], row["upper"]) == (2, 1, 0.5, 0.5, 0.5)
    assert result.undefined.rows() == [("a", "b", ["d1"])]
    # (b, a): d1: b wrong on q1, a right -> 1; d2: b wrong on q0, q2, a right on q0 -> 1/2; median 0.75
    row = result.table.filter(pl.col("primary") == "b").row(0, named=True)
    assert (row["lower"], row["median"], row["upper"]) == (0.5, 0.75, 1.0)
