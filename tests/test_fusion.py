"""Score fusion, MPF and rescue analysis (SPEC 5) against tests/reference/fusion.py."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from click.testing import CliRunner
from conftest import build_lake
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference import fusion as ref

from vpr_analytics.analytics import fusion
from vpr_analytics.analytics.folds import fold_frame
from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError

SETTINGS = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _selection(pairs: dict[int, list[str]]) -> pl.DataFrame:
    rows = [(q, t) for q, ts in pairs.items() for t in ts]
    return pl.DataFrame(rows, schema={"query_id": pl.Int32, "technique": pl.String}, orient="row")


@pytest.fixture
def toy(make_lake):
    # a: q0 [0, 1, 2]  -> (0, .5, 1) - eps, floored at eps: [.001, .499, .999]
    #    q1 [1, 1, 1]  -> constant: [.001, .001, .001]
    # b: q0 [4, 4, 0]  -> (1, 1, 0) - eps:                  [.999, .999, .001]
    #    q1 [0, 3, 3]  ->                                   [.001, .999, .999]
    a = np.array([[0, 1, 2], [1, 1, 1]], dtype=float)
    b = np.array([[4, 4, 0], [0, 3, 3]], dtype=float)
    return make_lake("toy", {"a": a, "b": b}, [[1], [2]])


def test_hand_worked_fusion(toy):
    with Engine(toy.root) as eng:
        out = fusion.fuse_fixed(eng, "toy", ["a", "b"]).rows(named=True)
    # q0 sums [1.000, 1.498, 1.000] -> ref 1, score 1.498 / 2 = 0.749; GT {1} -> correct
    # q1 sums [0.002, 1.000, 1.000] -> tie of refs 1 and 2 -> ref 1, score 1.0 / 2 = 0.5; GT {2} -> wrong
    assert [(r["query_id"], r["fused_ref_id"], r["n_fused"], r["correct"]) for r in out] == [(0, 1, 2, True), (1, 1, 2, False)]
    assert out[0]["fused_score"] == pytest.approx(0.749, abs=1e-11)
    assert out[1]["fused_score"] == pytest.approx(0.5, abs=1e-11)


def test_hand_worked_per_query_selection(toy):
    with Engine(toy.root) as eng:
        out = fusion.fuse_selection(eng, "toy", _selection({0: ["a"], 1: ["b", "a", "b"]})).rows(named=True)
    # q0 a alone: argmax [.001, .499, .999] = ref 2, score .999; q1 both (b listed twice counts once): ref 1
    assert [(r["fused_ref_id"], r["n_fused"]) for r in out] == [(2, 1), (1, 2)]
    assert out[0]["fused_score"] == pytest.approx(0.999, abs=1e-11)


def test_unknown_technique_in_selection(toy):
    with Engine(toy.root) as eng, pytest.raises(VprError, match="not in dataset toy"):
        fusion.fuse_selection(eng, "toy", _selection({0: ["a", "zzz"]}))


def _matrix(q: int, r: int, kind: str):
    """Strategy for a Q x R matrix: small integers (ties, constant rows) or floats."""
    if kind == "grid":
        elements = st.integers(0, 3).map(float)
    else:
        # a 1e-3 grid: min-max normalisation in double keeps such values apart (values closer than
        # double precision of the range, e.g. -1e-36 and 0 beside -1, merge in any implementation)
        elements = st.integers(-5000, 5000).map(lambda v: v / 1000)
    return st.lists(st.lists(elements, min_size=r, max_size=r), min_size=q, max_size=q).map(np.array)


@st.composite
def cases(draw, max_techniques: int = 3):
    q, r = draw(st.integers(1, 5)), draw(st.integers(1, 6))
    n_t = draw(st.integers(1, max_techniques))
    kind = draw(st.sampled_from(["grid", "float"]))
    matrices = {f"t{i}": draw(_matrix(q, r, kind)).astype(np.float32) for i in range(n_t)}
    if draw(st.booleans()):  # a constant row now and then, for every kind
        matrices["t0"][draw(st.integers(0, q - 1))] = draw(st.integers(-2, 2))
    gt = [draw(st.lists(st.integers(0, r - 1), max_size=2, unique=True)) for _ in range(q)]
    names = sorted(matrices)
    selection = {i: draw(st.lists(st.sampled_from(names), min_size=1, max_size=4)) for i in range(q)}
    return matrices, gt, selection


def _lake(tmp: str, matrices, gt):
    return build_lake(Path(tmp) / "lake", "hyp", matrices, gt)


@SETTINGS
@given(cases())
def test_fusion_and_rescue_match_reference(case):
    """One lake per example serves three checks: the fusion of the per-query selections, the
    fusion of t0 alone (must be t0's own top-1 match) and the rescue status."""
    matrices, gt, selection = case
    want = ref.fuse(matrices, selection, gt)
    top1 = {t: ref.top1(m) for t, m in matrices.items()}
    with tempfile.TemporaryDirectory() as tmp, Engine(_lake(tmp, matrices, gt).root) as eng:
        sel = _selection(selection)
        got = fusion.fuse_selection(eng, "hyp", sel)
        per_query = fusion.rescue(eng, "hyp", sel, got)
        alone_fused = fusion.fuse_fixed(eng, "hyp", ["t0"])
        own = eng.query("SELECT query_id, top1_ref_id, correct FROM outcomes WHERE technique = 't0' ORDER BY query_id")
    assert got["query_id"].to_list() == sorted(selection)
    for row in got.iter_rows(named=True):
        ref_id, score, correct = want[row["query_id"]]
        assert (row["fused_ref_id"], row["correct"]) == (ref_id, correct)
        assert row["fused_score"] == score  # exact: the same IEEE operations, integer sums
        assert row["n_fused"] == len(set(selection[row["query_id"]]))
        # each D^ is in [eps, 1 - eps], floored to a multiple of 2^-40 before summing
        assert fusion.EPS - 2.0**-40 <= row["fused_score"] <= 1 - fusion.EPS

    assert alone_fused["fused_ref_id"].to_list() == own["top1_ref_id"].to_list() == top1["t0"].tolist()
    assert alone_fused["correct"].to_list() == own["correct"].to_list()

    for row in per_query.iter_rows(named=True):
        q = row["query_id"]
        alone = [int(top1[t][q]) in gt[q] for t in sorted(set(selection[q]))]
        assert row["status"] == ref.rescue_status(alone, want[q][2])
        assert row["n_selected_correct"] == sum(alone)
    counts = fusion.rescue_counts(per_query)
    assert counts["status"].to_list() == list(fusion.RESCUE_STATUSES)
    assert counts["n_queries"].sum() == len(selection)


@SETTINGS
@given(cases(), st.integers(2, 3), st.integers(1, 3))
def test_mpf_matches_reference(case, k, size):
    matrices, gt, _ = case
    q = next(iter(matrices.values())).shape[0]
    if k > q or size > len(matrices):
        return
    folds = fold_frame(np.arange(q), k)
    correct = {t: np.array([int(m) in gt[i] for i, m in enumerate(ref.top1(mat))]) for t, mat in matrices.items()}
    want_choice = ref.mpf_choice(correct, folds["fold"].to_numpy(), size)
    want_sel = {i: want_choice[f] for i, f in enumerate(folds["fold"].to_list())}
    want = ref.fuse(matrices, want_sel, gt)
    with tempfile.TemporaryDirectory() as tmp, Engine(_lake(tmp, matrices, gt).root) as eng:
        fused, choice = fusion.mpf(eng, "hyp", sorted(matrices), folds, size=size)
    got_choice = {f: g.sort("rank")["technique"].to_list() for (f,), g in choice.group_by("fold")}
    assert got_choice == want_choice
    assert [(r["fused_ref_id"], r["fused_score"], r["correct"]) for r in fused.iter_rows(named=True)] == \
        [want[i] for i in range(q)]


def test_mpf_hand_worked(make_lake):
    # 4 queries, 2 folds ([0, 1], [2, 3]); GT = the diagonal of a 4 x 4 identity.
    # a right on q0, q1; b right on q1, q2, q3; c right on q0, q2 (row q of each: one-hot at its pick).
    pick = {"a": [0, 1, 0, 0], "b": [1, 1, 2, 3], "c": [0, 0, 2, 0]}
    mats = {t: np.eye(4)[p] for t, p in pick.items()}
    lake = make_lake("m", mats, [[0], [1], [2], [3]])
    with Engine(lake.root) as eng:
        _, choice = fusion.mpf(eng, "m", ["a", "b", "c"], fold_frame(np.arange(4), 2), size=2)
    # held-out fold 0 trains on q2, q3: b 2, c 1, a 0 -> [b, c]
    # held-out fold 1 trains on q0, q1: a 2, then b (q1) and c (q0) 1 each -> tie by id -> [a, b]
    assert {f: g.sort("rank")["technique"].to_list() for (f,), g in choice.group_by("fold")} == {0: ["b", "c"], 1: ["a", "b"]}
    assert choice.filter(pl.col("fold") == 0)["train_accuracy"].to_list() == [1.0, 0.5]


def test_mpf_size_errors(toy):
    with Engine(toy.root) as eng:
        with pytest.raises(VprError, match="mpf-size 3 is more than the 2"):
            fusion.mpf_choice(eng, "toy", ["a", "b"], fold_frame(np.arange(2), 2), size=3)
        with pytest.raises(VprError, match="at least 1"):
            fusion.mpf_choice(eng, "toy", ["a", "b"], fold_frame(np.arange(2), 2), size=0)


def test_rescue_hand_worked(make_lake):
    # refs 0..2, GT q0 {2}, q1 {0}. a picks ref 1 on both, b picks ref 0 on q0, ref 1 on q1.
    # q0: a [0, 1, .5] -> [.001, .999, .499]; b [1, 0, .9] -> [.999, .001, .899];
    #     sums [1.0, 1.0, 1.398] -> ref 2: right although a (1) and b (0) are wrong -> rescued
    # q1: a [0, 1, 0] -> [.001, .999, .001]; b [.5, 1, 0] -> [.499, .999, .001]; sums -> ref 1, wrong
    #     while a, b are wrong too -> missed
    a = np.array([[0, 1, 0.5], [0, 1, 0]])
    b = np.array([[1, 0, 0.9], [0.5, 1, 0]])
    lake = make_lake("r", {"a": a, "b": b}, [[2], [0]])
    with Engine(lake.root) as eng:
        sel = fusion.fixed_selection(np.arange(2), ["a", "b"])
        out = fusion.rescue(eng, "r", sel, fusion.fuse_selection(eng, "r", sel))
    assert out["status"].to_list() == ["rescued", "missed"]


def test_cli_fuse(toy):
    res = CliRunner().invoke(cli, ["--lake", str(toy.root), "fuse", "--dataset", "toy", "--techniques", "a,b",
                                   "--format", "csv"])
    assert res.exit_code == 0, res.output
    lines = res.stdout.strip().splitlines()
    assert lines[0] == "system,techniques,n_correct,accuracy,auc_pr,ep"
    # one of the two queries right (see test_hand_worked_fusion)
    assert lines[1].startswith("fuse,a;b,1,0.5,")
    # the per-query decisions are stored and seen as system fuse:a+b in system_outcomes
    with Engine(toy.root) as eng:
        stored = eng.query("SELECT system, family, run_id, query_id, correct, cost FROM system_outcomes "
                           "WHERE family = 'fusion' ORDER BY query_id")
        runs = eng.query("SELECT techniques, combination FROM fuse_runs")
    assert stored["system"].unique().to_list() == ["fuse:a+b"] and stored["cost"].to_list() == [2, 2]
    assert stored["correct"].sum() == 1 and stored["run_id"][0].startswith("a+b-")
    assert runs["techniques"][0].to_list() == ["a", "b"] and runs["combination"][0] == "a+b"
    for extra in ([], ["--no-save"]):
        again = CliRunner().invoke(cli, ["--lake", str(toy.root), "fuse", "-d", "toy", "-t", "a,b", *extra])
        assert again.exit_code == 0
    with Engine(toy.root) as eng:  # the same run is replaced, never doubled; --no-save writes nothing
        assert eng.query("SELECT count(*) AS n FROM fuse_decisions")["n"][0] == 2


def test_cli_fuse_unknown_technique(toy):
    res = CliRunner().invoke(cli, ["--lake", str(toy.root), "fuse", "--dataset", "toy", "--techniques", "a,zz"])
    assert res.exit_code != 0
    assert "unknown technique 'zz'" in str(res.exception) + res.output
