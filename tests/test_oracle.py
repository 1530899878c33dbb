"""k-way oracle subsets (SPEC 2, beyond the thesis): bitset search vs brute force, invariants, SQL, CLI."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from reference import complementarity as ref
from test_complementarity import one_hot, write_outcomes

from vpr_analytics.analytics import oracle
from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError


def matrices(max_q: int = 20, max_n: int = 6):
    return st.tuples(st.integers(1, max_q), st.integers(1, max_n)).flatmap(lambda s: arrays(bool, s))


def reference_greedy(correct: np.ndarray, k: int) -> list[int]:
    """Add, k times, the column covering most new queries (ties: lowest index)."""
    chosen: list[int] = []
    covered = np.zeros(correct.shape[0], dtype=bool)
    for _ in range(k):
        gains = [(-1 if j in chosen else int((correct[:, j] & ~covered).sum())) for j in range(correct.shape[1])]
        j = int(np.argmax(gains))
        chosen.append(j)
        covered |= correct[:, j]
    return chosen


def test_hand_worked():
    # 4 queries x 3 techniques; columns a, b, c:
    #   q0: a      a alone: 2 / 4     union a|b = {q0,q1,q2} = 3/4   a|c = {q0,q1,q3} = 3/4
    #   q1: a b    b alone: 2 / 4     b|c = {q1,q2,q3} = 3/4
    #   q2:   b    c alone: 1 / 4     a|b|c = 4/4
    #   q3:     c
    correct = np.array([[1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1]], dtype=bool)
    one = oracle.best_subsets(correct, ["a", "b", "c"], 1, top=3)
    assert one["techniques"].to_list() == [["a"], ["b"], ["c"]]
    assert one["oracle_accuracy"].to_list() == [0.5, 0.5, 0.25]
    two = oracle.best_subsets(correct, ["a", "b", "c"], 2, top=3)
    # all three pairs reach 3/4; ties ranked by the subset's (sorted) indices: ab, ac, bc
    assert two["techniques"].to_list() == [["a", "b"], ["a", "c"], ["b", "c"]]
    assert two["n_correct"].to_list() == [3, 3, 3]
    # a|c: a first (2 queries), then c adds q3 -> gains 2/4, 1/4
    assert two["marginal_gains"].to_list()[1] == [0.5, 0.25]
    three = oracle.best_subsets(correct, ["a", "b", "c"], 3)
    assert three.row(0, named=True)["oracle_accuracy"] == 1.0
    assert three["method"].to_list() == ["exhaustive"]


@settings(max_examples=60, deadline=None)
@given(matrices(), st.data())
def test_exhaustive_matches_brute_force(correct, data):
    n = correct.shape[1]
    k = data.draw(st.integers(1, n))
    top = data.draw(st.integers(1, 4))
    names = [f"t{j}" for j in range(n)]
    table = oracle.best_subsets(correct, names, k, top=top, method="exhaustive")
    best, best_sets = ref.best_oracle(correct, k)
    assert table.height == min(top, math.comb(n, k))
    first = table.row(0, named=True)
    assert first["oracle_accuracy"] == pytest.approx(best)
    assert tuple(sorted(int(t[1:]) for t in first["techniques"])) == best_sets[0]
    accs = table["oracle_accuracy"].to_list()
    assert accs == sorted(accs, reverse=True)
    for row in table.iter_rows(named=True):
        subset = tuple(int(t[1:]) for t in row["techniques"])
        assert len(set(subset)) == k == row["size"]
        assert row["oracle_accuracy"] == pytest.approx(ref.oracle_accuracy(correct, subset))
        assert row["n_correct"] / row["n_queries"] == pytest.approx(row["oracle_accuracy"])
        gains = row["marginal_gains"]
        assert sum(gains) == pytest.approx(row["oracle_accuracy"])
        # greedy order on a coverage function: gains never increase, first = best member alone
        assert all(g1 >= g2 - 1e-12 for g1, g2 in zip(gains, gains[1:], strict=False))
        assert gains[0] == pytest.approx(max(correct[:, list(subset)].mean(axis=0)))


@settings(max_examples=60, deadline=None)
@given(matrices())
def test_oracle_accuracy_never_decreases_with_k(correct):
    n = correct.shape[1]
    names = [f"t{j}" for j in range(n)]
    for method in ("exhaustive", "greedy"):
        accs = [oracle.best_subsets(correct, names, k, method=method)["oracle_accuracy"][0] for k in range(1, n + 1)]
        assert all(a <= b + 1e-12 for a, b in zip(accs, accs[1:], strict=False)), (method, accs)
        assert accs[-1] == pytest.approx(correct.any(axis=1).mean())


@settings(max_examples=60, deadline=None)
@given(matrices(), st.data())
def test_greedy_matches_reference_and_its_guarantee(correct, data):
    n = correct.shape[1]
    k = data.draw(st.integers(1, n))
    names = [f"t{j}" for j in range(n)]
    row = oracle.best_subsets(correct, names, k, method="greedy").row(0, named=True)
    assert row["method"] == "greedy"
    want = reference_greedy(correct, k)
    assert row["oracle_accuracy"] == pytest.approx(ref.oracle_accuracy(correct, tuple(want)))
    # greedy max-coverage reaches at least (1 - 1/e) of the optimum
    best, _ = ref.best_oracle(correct, k)
    assert row["oracle_accuracy"] >= (1 - 1 / math.e) * best - 1e-12
    # a beam of width 3: distinct valid subsets, ranked, each accuracy right
    wide = oracle.best_subsets(correct, names, k, method="greedy", top=3)
    subsets = [tuple(sorted(int(t[1:]) for t in ts)) for ts in wide["techniques"].to_list()]
    assert len(set(subsets)) == len(subsets) == min(3, math.comb(n, k))
    assert wide["oracle_accuracy"].to_list() == sorted(wide["oracle_accuracy"].to_list(), reverse=True)
    for s, acc in zip(subsets, wide["oracle_accuracy"].to_list(), strict=True):
        assert acc == pytest.approx(ref.oracle_accuracy(correct, s))


def test_auto_switches_to_greedy_above_the_limit():
    correct = np.eye(6, dtype=bool)
    names = [f"t{j}" for j in range(6)]
    assert oracle.best_subsets(correct, names, 3, max_exhaustive=20)["method"][0] == "exhaustive"  # C(6,3) = 20
    assert oracle.best_subsets(correct, names, 3, max_exhaustive=19)["method"][0] == "greedy"


@pytest.mark.parametrize(("k", "top", "method", "message"), [
    (0, 1, "auto", "--size must be between 1 and the 3"),
    (4, 1, "auto", "--size must be between 1 and the 3"),
    (2, 0, "auto", "--top must be at least 1"),
    (2, 1, "best", "unknown oracle method"),
])
def test_bad_arguments(k, top, method, message):
    with pytest.raises(VprError, match=message):
        oracle.best_subsets(np.ones((4, 3), dtype=bool), ["a", "b", "c"], k, top=top, method=method)


@settings(max_examples=30, deadline=None)
@given(matrices(max_q=10, max_n=4), st.data())
def test_sql_matrix_and_union_match_numpy(correct, data):
    n = correct.shape[1]
    names = [f"t{j}" for j in range(n)]
    subset = data.draw(st.lists(st.integers(0, n - 1), min_size=1, max_size=n, unique=True))
    with tempfile.TemporaryDirectory() as tmp:
        write_outcomes(Path(tmp), "d", correct, np.zeros(correct.shape, np.int32), names)
        with Engine(tmp) as eng:
            matrix, got_names = oracle.outcome_matrix(eng, "d")
            sql = oracle.oracle_accuracy(eng, "d", [names[j] for j in subset])
            table = oracle.oracle_subsets(eng, "d", len(subset), top=1)
    assert got_names == names and np.array_equal(matrix, correct)
    assert sql["oracle_accuracy"] == pytest.approx(ref.oracle_accuracy(correct, tuple(subset)))
    assert sql["n_queries"] == correct.shape[0]
    assert table["oracle_accuracy"][0] == pytest.approx(ref.best_oracle(correct, len(subset))[0])


def test_cli_oracle(make_lake):
    gt = [[0], [1], [2], [3]]
    lake = make_lake("toy", {"a": one_hot([0, 1, 0, 0], 4), "b": one_hot([1, 1, 2, 0], 4),
                             "c": one_hot([1, 0, 0, 3], 4)}, gt)
    res = CliRunner().invoke(cli, ["--lake", str(lake.root), "oracle", "--dataset", "toy", "--size", "2",
                                   "--top", "2", "--format", "csv"])
    assert res.exit_code == 0, res.output
    lines = res.stdout.strip().splitlines()
    assert lines[0] == ",".join(oracle.COLUMNS)
    # a = {q0, q1}, b = {q1, q2}, c = {q3}: a|b = 3, a|c = 3, b|c = 3 -> top 2 are ab, ac
    assert lines[1].startswith("1,a;b,2,3,4,0.75,0.5;0.25,exhaustive")
    assert lines[2].startswith("2,a;c,2,3,4,0.75,0.5;0.25,exhaustive")
    with Engine(lake.root) as eng:
        stored = eng.query("SELECT * FROM oracle_subsets ORDER BY rank")
    assert stored["rank"].to_list() == [1, 2] and stored["candidates"][0].to_list() == ["a", "b", "c"]
    bad = CliRunner().invoke(cli, ["--lake", str(lake.root), "oracle", "-d", "toy", "--size", "5"])
    assert bad.exit_code != 0 and "--size must be between 1 and the 3" in str(bad.exception)
    bad = CliRunner().invoke(cli, ["--lake", str(lake.root), "oracle", "-d", "toy", "-k", "2", "-t", "zzz"])
    assert bad.exit_code != 0 and "unknown technique 'zzz'" in str(bad.exception)
