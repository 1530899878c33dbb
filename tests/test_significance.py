"""McNemar-like significance (SPEC 7): hand-worked values, reference on random inputs, antisymmetry, CLI."""

from __future__ import annotations

import math
import tempfile

import numpy as np
import polars as pl
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from reference import complementarity as ref
from test_complementarity import one_hot

from vpr_analytics.analytics.significance import PAIR_COLUMNS, mcnemar, mcnemar_pairs, mcnemar_z
from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError


def test_hand_worked():
    # first  = [1, 1, 1, 0, 0], second = [0, 0, 1, 1, 0]
    # N_sf = q0, q1 = 2; N_fs = q3 = 1; Z = (2 - 1) / sqrt(3) = 0.57735
    # p: Binomial(3, 0.5) pmf = 1/8, 3/8, 3/8, 1/8; every outcome is as likely or less than
    #    pmf(2) = 3/8, so the two-sided p is 1
    r = mcnemar(np.array([1, 1, 1, 0, 0], bool), np.array([0, 0, 1, 1, 0], bool))
    assert (r["n_first_only"], r["n_second_only"]) == (2, 1)
    assert r["z"] == pytest.approx(1 / math.sqrt(3))
    assert r["p_value"] == pytest.approx(1.0)
    assert r["significant"] is False
    # N_sf = 9, N_fs = 1: Z = 8 / sqrt(10) = 2.5298 >= 1.96;
    # p = 2 * P(X <= 1 | n = 10) = 2 * (1 + 10) / 1024 = 0.021484375
    a = np.array([True] * 9 + [False] + [True] * 5)
    b = np.array([False] * 9 + [True] + [True] * 5)
    r = mcnemar(a, b)
    assert (r["n_first_only"], r["n_second_only"]) == (9, 1)
    assert r["z"] == pytest.approx(8 / math.sqrt(10))
    assert r["p_value"] == pytest.approx(22 / 1024)
    assert r["significant"] is True


def test_both_counts_zero():
    r = mcnemar(np.array([True, False]), np.array([True, False]))
    assert r == {"n_first_only": 0, "n_second_only": 0, "z": 0.0, "p_value": 1.0, "significant": False}
    assert mcnemar(np.array([], bool), np.array([], bool))["z"] == 0.0
    assert list(mcnemar_z(np.array([0, 3]), np.array([0, 1]))) == [0.0, 1.0]


def test_accepts_zero_one_and_refuses_bad_input():
    assert mcnemar([1, 0, 1], [0, 0, 1])["n_first_only"] == 1
    with pytest.raises(VprError, match="aligned 1-D"):
        mcnemar(np.ones(3, bool), np.ones(4, bool))
    with pytest.raises(VprError, match="boolean"):
        mcnemar(np.array([0.5, 1.0]), np.array([1.0, 1.0]))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 40).flatmap(lambda n: st.tuples(arrays(bool, n), arrays(bool, n))))
def test_matches_reference_and_is_antisymmetric(pair):
    a, b = pair
    got, want = mcnemar(a, b), ref.mcnemar(a, b)
    assert got == pytest.approx(want)
    back = mcnemar(b, a)
    assert back["z"] == -got["z"] or (back["z"] == 0 and got["z"] == 0)
    assert back["p_value"] == pytest.approx(got["p_value"])
    assert (back["n_first_only"], back["n_second_only"]) == (got["n_second_only"], got["n_first_only"])
    assert back["significant"] == got["significant"] == (abs(got["z"]) >= 1.96)
    assert 0.0 <= got["p_value"] <= 1.0


def long_frames():
    """A long frame (system, query_id, correct) for 2-4 systems; some systems miss some queries."""
    return st.tuples(st.integers(1, 15), st.integers(2, 4)).flatmap(
        lambda s: st.tuples(arrays(bool, s), arrays(bool, s))
    )


@settings(max_examples=40, deadline=None)
@given(long_frames())
def test_pairs_match_reference(data):
    correct, present = data
    q, n = correct.shape
    names = [f"s{j}" for j in range(n)]
    present[:, 0] = True  # s0 answers everything; others may skip queries (never query 0)
    present[0, :] = True
    rows = [(names[j], i, bool(correct[i, j])) for j in range(n) for i in range(q) if present[i, j]]
    frame = pl.DataFrame(rows, schema={"system": pl.String, "query_id": pl.Int32, "correct": pl.Boolean}, orient="row")
    with tempfile.TemporaryDirectory() as tmp, Engine(tmp) as eng:
        table = mcnemar_pairs(eng, frame)
    assert table.columns == PAIR_COLUMNS
    assert table.height == n * (n - 1)
    assert [(r[0], r[1]) for r in table.select("first", "second").rows()] == [
        (a, b) for a in names for b in names if a != b
    ]
    for r in table.iter_rows(named=True):
        i, j = names.index(r["first"]), names.index(r["second"])
        both = present[:, i] & present[:, j]
        want = ref.mcnemar(correct[both, i], correct[both, j])
        assert {k: r[k] for k in want} == pytest.approx(want)
    z = {(r["first"], r["second"]): r["z"] for r in table.iter_rows(named=True)}
    assert all(z[(a, b)] == -z[(b, a)] for a, b in z)


def test_pairs_subset_order_and_errors():
    frame = pl.DataFrame({"system": ["a", "a", "b", "b", "c", "c"], "query_id": [0, 1] * 3,
                          "correct": [True, True, False, True, True, False]})
    with tempfile.TemporaryDirectory() as tmp, Engine(tmp) as eng:
        t = mcnemar_pairs(eng, frame, ["c", "a"])
        assert t.select("first", "second").rows() == [("c", "a"), ("a", "c")]
        assert t["n_second_only"].to_list() == [1, 0]  # a right on q1 where c is wrong
        with pytest.raises(VprError, match=r"system\(s\) \['zzz'\] not in the outcomes"):
            mcnemar_pairs(eng, frame, ["a", "zzz"])
        with pytest.raises(VprError, match="at least two systems"):
            mcnemar_pairs(eng, frame, ["a"])
        with pytest.raises(VprError, match="lacks column"):
            mcnemar_pairs(eng, frame.drop("correct"))
        with pytest.raises(VprError, match="more than one outcome for system 'a', query 0"):
            mcnemar_pairs(eng, pl.concat([frame, frame.head(1)]))


def test_cli_mcnemar(make_lake):
    gt = [[0], [1], [2], [3]]
    lake = make_lake("toy", {"a": one_hot([0, 1, 2, 0], 4), "b": one_hot([1, 1, 2, 3], 4),
                             "c": one_hot([1, 0, 0, 0], 4)}, gt)
    res = CliRunner().invoke(cli, ["--lake", str(lake.root), "mcnemar", "--dataset", "toy", "--format", "csv"])
    assert res.exit_code == 0, res.output
    lines = res.stdout.strip().splitlines()
    assert lines[0] == ",".join(PAIR_COLUMNS)
    assert len(lines) == 1 + 6
    # a right on q0, q1, q2; c right on none: N_sf = 3, N_fs = 0, Z = 3 / sqrt(3) = 1.732; p = 2 / 8
    assert lines[2].startswith("a,c,3,0,1.73205")
    assert lines[2].endswith(",0.25,false")
    with Engine(lake.root) as eng:
        assert eng.query("SELECT count(*) AS n FROM mcnemar_pairs WHERE dataset = 'toy'")["n"][0] == 6
    res = CliRunner().invoke(cli, ["--lake", str(lake.root), "mcnemar", "-d", "toy", "-t", "a,b", "--format", "csv"])
    assert len(res.stdout.strip().splitlines()) == 3
    for args, message in ((["-t", "zzz"], "unknown technique 'zzz'"), (["-t", "a"], "at least two systems")):
        bad = CliRunner().invoke(cli, ["--lake", str(lake.root), "mcnemar", "-d", "toy", *args])
        assert bad.exit_code != 0 and message in str(bad.exception)
