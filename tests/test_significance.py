"""Significance (docs/methods.md §7): hand-worked values, scipy on random inputs, Holm, Wilson,
unordered pairs, references, CLI."""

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
from scipy.stats import binomtest
from test_complementarity import one_hot

from vpr_analytics.analytics.significance import (
    PAIR_COLUMNS,
    binomial_p,
    comparison_family,
    holm,
    mcnemar,
    mcnemar_pairs,
    mcnemar_z,
    reference_counts,
    wilson,
    with_significance,
)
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
    assert r["significant"] is False and r["z_significant"] is False
    # N_sf = 9, N_fs = 1: Z = 8 / sqrt(10) = 2.5298 >= 1.96;
    # p = 2 * P(X <= 1 | n = 10) = 2 * (1 + 10) / 1024 = 0.021484375 < 0.05
    a = np.array([True] * 9 + [False] + [True] * 5)
    b = np.array([False] * 9 + [True] + [True] * 5)
    r = mcnemar(a, b)
    assert (r["n_first_only"], r["n_second_only"]) == (9, 1)
    assert r["z"] == pytest.approx(8 / math.sqrt(10))
    assert r["p_value"] == pytest.approx(22 / 1024)
    assert r["significant"] is True and r["z_significant"] is True


def test_four_against_none_is_not_significant():
    # the case: N_sf = 0, N_fs = 4: Z = -4 / sqrt(4) = -2.00, so |Z| >= 1.96, but
    # p = 2 * P(X <= 0 | n = 4) = 2 / 16 = 0.125: not significant
    r = mcnemar(np.zeros(4, bool), np.ones(4, bool))
    assert r["z"] == pytest.approx(-2.0)
    assert r["p_value"] == pytest.approx(0.125)
    assert r["significant"] is False and r["z_significant"] is True


def test_both_counts_zero():
    r = mcnemar(np.array([True, False]), np.array([True, False]))
    assert r == {"n_first_only": 0, "n_second_only": 0, "z": 0.0, "p_value": 1.0, "significant": False,
                 "z_significant": False}
    assert mcnemar(np.array([], bool), np.array([], bool))["z"] == 0.0
    assert list(mcnemar_z(np.array([0, 3]), np.array([0, 1]))) == [0.0, 1.0]
    assert list(binomial_p(np.array([0]), np.array([0]))) == [1.0]


def test_accepts_zero_one_and_refuses_bad_input():
    assert mcnemar([1, 0, 1], [0, 0, 1])["n_first_only"] == 1
    with pytest.raises(VprError, match="aligned 1-D"):
        mcnemar(np.ones(3, bool), np.ones(4, bool))
    with pytest.raises(VprError, match="boolean"):
        mcnemar(np.array([0.5, 1.0]), np.array([1.0, 1.0]))


def test_binomial_p_equals_binomtest_on_a_grid():
    a, b = np.meshgrid(np.arange(0, 41), np.arange(0, 41))
    got = binomial_p(a.ravel(), b.ravel())
    want = [binomtest(x, x + y, 0.5).pvalue if x + y else 1.0 for x, y in zip(a.ravel(), b.ravel(), strict=True)]
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-300)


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
    assert back["significant"] == got["significant"] == (got["p_value"] < 0.05)
    assert back["z_significant"] == got["z_significant"] == (abs(got["z"]) >= 1.96)
    assert 0.0 <= got["p_value"] <= 1.0


def test_holm_hand_worked():
    # p = 0.01, 0.04, 0.03, 0.005 (m = 4); ascending 0.005, 0.01, 0.03, 0.04 scaled by 4, 3, 2, 1:
    # 0.02, 0.03, 0.06, 0.04; running max 0.02, 0.03, 0.06, 0.06 -> back in input order:
    assert list(holm([0.01, 0.04, 0.03, 0.005])) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    # capped at 1, NaN stays out of the family (m = 2 here: 2 * 0.6 = 1.2 -> 1)
    out = holm([0.6, math.nan, 0.7])
    assert out[0] == 1.0 and math.isnan(out[1]) and out[2] == 1.0
    assert holm([]).size == 0


@settings(max_examples=80, deadline=None)
@given(st.lists(st.sampled_from([0.0, 0.001, 0.01, 0.02, 0.05, 0.3, 1.0]) | st.floats(0, 1), min_size=1, max_size=30))
def test_holm_matches_reference_and_ignores_tie_order(p):
    got = holm(p)
    assert list(got) == pytest.approx(ref.holm(p))
    assert all(g >= x for g, x in zip(got, p, strict=True))  # never smaller than p
    perm = np.random.default_rng(len(p)).permutation(len(p))
    assert list(holm(np.asarray(p)[perm])) == pytest.approx(list(got[perm]))


def test_wilson_hand_worked_and_scipy():
    # k = 0, n = 10, z = 1.959964: denominator 2 (10 + z^2) = 27.683; centre = z^2 / 27.683 = 0.13877;
    # half-width = z * sqrt(z^2 + 0) / 27.683 = 0.13877: [0, 0.27753]
    low, high = wilson([0], [10])
    assert low[0] == pytest.approx(0.0, abs=1e-15) and high[0] == pytest.approx(0.277532, abs=1e-6)
    low, high = wilson([0, 1, 5, 520, 607], [1, 3, 10, 607, 607])
    for k, n, lo, hi in zip([0, 1, 5, 520, 607], [1, 3, 10, 607, 607], low, high, strict=True):
        ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert (lo, hi) == pytest.approx((ci.low, ci.high), abs=1e-12)
    low, high = wilson([0], [0])
    assert math.isnan(low[0]) and math.isnan(high[0])


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 2000).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_matches_scipy(kn):
    k, n = kn
    low, high = wilson([k], [n])
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert (low[0], high[0]) == pytest.approx((ci.low, ci.high), abs=1e-12)
    assert low[0] <= k / n <= high[0]


def test_with_significance_family_and_exclusions():
    frame = pl.DataFrame({"n_first_only": [9, 0, 3], "n_second_only": [1, 4, 0]})
    out = with_significance(frame, p_name="p")
    p = [22 / 1024, 0.125, 0.25]
    assert out["p"].to_list() == pytest.approx(p)
    assert out["p_holm"].to_list() == pytest.approx(ref.holm(p))
    assert out["significant"].to_list() == [False, False, False]  # 3 * 0.0215 = 0.064 > 0.05
    assert out["z_significant"].to_list() == [True, True, False]
    alone = with_significance(frame, family=False)
    assert "p_holm" not in alone.columns and alone["significant"].to_list() == [True, False, False]
    keep = with_significance(frame, in_family=pl.Series([True, False, False]))
    assert keep["p_holm"].to_list() == pytest.approx(p)  # a family of one, the others as they are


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
        both = mcnemar_pairs(eng, frame, both_orders=True)
    assert table.columns == PAIR_COLUMNS
    assert table.height == n * (n - 1) // 2
    assert sorted(tuple(sorted(r)) for r in table.select("first", "second").rows()) == [
        (a, b) for i, a in enumerate(names) for b in names[i + 1:]]
    want_p = []
    for r in table.iter_rows(named=True):
        i, j = names.index(r["first"]), names.index(r["second"])
        shared = present[:, i] & present[:, j]
        want = ref.mcnemar(correct[shared, i], correct[shared, j])
        assert r["n_first_only"] >= r["n_second_only"] and r["z"] >= 0  # first = the better
        if r["n_first_only"] == r["n_second_only"]:
            assert i < j  # a tie keeps the order of the systems
        assert {k: r[k] for k in ("n_first_only", "n_second_only", "z", "p_value", "z_significant")} == \
            pytest.approx({k: want[k] for k in ("n_first_only", "n_second_only", "z", "p_value", "z_significant")})
        want_p.append(want["p_value"])
    assert table["p_holm"].to_list() == pytest.approx(ref.holm(want_p))
    assert table["significant"].to_list() == [p < 0.05 for p in table["p_holm"].to_list()]
    assert both.height == n * (n - 1)
    z = {(r["first"], r["second"]): r["z"] for r in both.iter_rows(named=True)}
    assert all(z[(a, b)] == -z[(b, a)] for a, b in z)


def test_pairs_subset_order_and_errors():
    frame = pl.DataFrame({"system": ["a", "a", "b", "b", "c", "c"], "query_id": [0, 1] * 3,
                          "correct": [True, True, False, True, True, False]})
    with tempfile.TemporaryDirectory() as tmp, Engine(tmp) as eng:
        t = mcnemar_pairs(eng, frame, ["c", "a"])
        # a is right on q1 where c is wrong: a is the better, first
        assert t.select("first", "second", "n_first_only", "n_second_only").rows() == [("a", "c", 1, 0)]
        t = mcnemar_pairs(eng, frame, ["b", "c"])  # one query each: a tie keeps the given order
        assert t.select("first", "second").rows() == [("b", "c")]
        with pytest.raises(VprError, match=r"system\(s\) \['zzz'\] not in the outcomes"):
            mcnemar_pairs(eng, frame, ["a", "zzz"])
        with pytest.raises(VprError, match="at least two systems"):
            mcnemar_pairs(eng, frame, ["a"])
        with pytest.raises(VprError, match="lacks column"):
            mcnemar_pairs(eng, frame.drop("correct"))
        with pytest.raises(VprError, match="more than one outcome for system 'a', query 0"):
            mcnemar_pairs(eng, pl.concat([frame, frame.head(1)]))


def test_reference_counts_and_family():
    # a = [1, 1], b = [0, 1], c = [1, 0]; against reference a: b has N_sf = 0, N_fs = 1; c the same
    frame = pl.DataFrame({"system": ["a", "a", "b", "b", "c", "c"], "query_id": [0, 1] * 3,
                          "correct": [True, True, False, True, True, False]})
    with tempfile.TemporaryDirectory() as tmp, Engine(tmp) as eng:
        counts = reference_counts(eng, frame, "a")
        assert counts.select("first", "second", "n_first_only", "n_second_only", "n_queries").rows() == [
            ("b", "a", 0, 1, 2), ("c", "a", 0, 1, 2)]
        family = comparison_family(eng, frame, ["b", "c"], ["a"])
        # the pair (b, c) once, then each against a: three rows, one Holm family of 3
        assert family.select("first", "second").rows() == [("b", "c"), ("b", "a"), ("c", "a")]
        assert family["p_holm"].to_list() == pytest.approx(ref.holm(family["p_value"].to_list()))
        only = comparison_family(eng, frame, ["b", "c", "a"], ["a"], pairs=False, p_name="p")
        assert only.select("first", "second").rows() == [("b", "a"), ("c", "a")] and "p" in only.columns
        with pytest.raises(VprError, match="reference system 'zz'"):
            reference_counts(eng, frame, "zz")


def test_cli_mcnemar(make_lake):
    gt = [[0], [1], [2], [3]]
    lake = make_lake("toy", {"a": one_hot([0, 1, 2, 0], 4), "b": one_hot([1, 1, 2, 3], 4),
                             "c": one_hot([1, 0, 0, 0], 4)}, gt)
    res = CliRunner().invoke(cli, ["--lake", str(lake.root), "mcnemar", "--dataset", "toy", "--format", "csv"])
    assert res.exit_code == 0, res.output
    lines = res.stdout.strip().splitlines()
    assert lines[0] == ",".join(PAIR_COLUMNS)
    assert len(lines) == 1 + 3  # each pair once
    # a right on q0, q1, q2; c right on none: N_sf = 3, N_fs = 0, Z = 3 / sqrt(3) = 1.732; p = 2 / 8;
    # p_holm: the three p are (a, b) 1, (a, c) 0.25, (b, c) 0.25 -> 3 * 0.25 = 0.75, 0.75, 1
    assert lines[2].startswith("a,c,3,0,1.73205")
    assert lines[2].endswith(",0.25,0.75,false,false")
    with Engine(lake.root) as eng:
        stored = eng.query("SELECT * FROM mcnemar_pairs WHERE dataset = 'toy' ORDER BY first, second")
        assert stored.height == 3 and stored["p_holm"].to_list() == pytest.approx([1.0, 0.75, 0.75])
    res = CliRunner().invoke(cli, ["--lake", str(lake.root), "mcnemar", "-d", "toy", "-t", "a,b", "--format", "csv"])
    assert len(res.stdout.strip().splitlines()) == 2
    for args, message in ((["-t", "zzz"], "unknown technique 'zzz'"), (["-t", "a"], "at least two systems")):
        bad = CliRunner().invoke(cli, ["--lake", str(lake.root), "mcnemar", "-d", "toy", *args])
        assert bad.exit_code != 0 and message in str(bad.exception)
