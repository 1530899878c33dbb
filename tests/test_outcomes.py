"""sql/outcomes/outcomes.sql against the numpy oracle in tests/reference/outcomes.py."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
from conftest import build_lake
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reference.outcomes import outcomes_reference

from vpr_analytics.engine import Engine
from vpr_analytics.ingest.ground_truth import GroundTruth


def lake_outcomes(root: Path, dataset: str, technique: str):
    with Engine(root) as eng:
        return eng.query("SELECT * FROM outcomes WHERE dataset = $d AND technique = $t ORDER BY query_id",
                         {"d": dataset, "t": technique})


def test_hand_worked_ties_and_empty_gt(make_lake):
    # query 0: [3, 5, 5] -> max 5 at refs 1 and 2, tie to the lowest id: top1 = 1; top2 = 5 (ref 2);
    #          GT {2}: order (1, 2, 0) puts ref 2 at rank 2 -> wrong, first_correct_rank 2
    # query 1: [7, 1, 7] -> top1 = 0 (tie with ref 2), top2 = 7; GT {0, 2} -> correct, rank 1
    # query 2: [0, 0, 0] -> top1 = 0, top2 = 0; GT {} -> never correct, rank null
    sim = np.array([[3, 5, 5], [7, 1, 7], [0, 0, 0]], dtype=np.float32)
    lake = make_lake("toy", {"t": sim}, [[2], [0, 2], []])
    got = lake_outcomes(lake.root, "toy", "t")
    assert got["top1_ref_id"].to_list() == [1, 0, 0]
    assert got["top1_score"].to_list() == [5.0, 7.0, 0.0]
    assert got["top2_score"].to_list() == [5.0, 7.0, 0.0]
    assert got["correct"].to_list() == [False, True, False]
    assert got["first_correct_rank"].to_list() == [2, 1, None]


def test_single_reference_has_no_runner_up(make_lake):
    # R = 1: the only ref is the top-1; no other ref, so top2_score is null
    lake = make_lake("one", {"t": np.array([[0.5], [-1.0]], dtype=np.float32)}, [[0], []])
    got = lake_outcomes(lake.root, "one", "t")
    assert got["top1_ref_id"].to_list() == [0, 0]
    assert got["top2_score"].to_list() == [None, None]
    assert got["correct"].to_list() == [True, False]
    assert got["first_correct_rank"].to_list() == [1, None]


@st.composite
def problems(draw):
    n_q = draw(st.integers(1, 6))
    n_r = draw(st.integers(1, 6))
    n_t = draw(st.integers(1, 2))
    cell = st.integers(-3, 3)  # few distinct values: many ties
    mats = [np.array(draw(st.lists(st.lists(cell, min_size=n_r, max_size=n_r), min_size=n_q, max_size=n_q)),
                     dtype=np.float32) for _ in range(n_t)]
    gt = np.array(draw(st.lists(st.lists(st.booleans(), min_size=n_r, max_size=n_r), min_size=n_q,
                                max_size=n_q)), dtype=bool)
    if draw(st.booleans()):
        gt[draw(st.integers(0, n_q - 1))] = False  # at least one query with empty GT
    return mats, gt


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems())
def test_outcomes_sql_matches_numpy(problem):
    mats, gt = problem
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "lake"
        build_lake(root, "h", {f"t{i}": m for i, m in enumerate(mats)},
                   GroundTruth.from_matrix(gt, kind="test", source="hypothesis"))
        for i, m in enumerate(mats):
            got = lake_outcomes(root, "h", f"t{i}")
            want = outcomes_reference(m, gt)
            assert got["query_id"].to_list() == list(range(m.shape[0]))
            for col, values in want.items():
                assert got[col].to_list() == values, col
