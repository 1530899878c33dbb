"""`vpr recommend` (docs/methods.md §14): nested cross-validation over the candidate grid."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest

from tests.conftest import build_lake
from tests.lake_helpers import every_file, run
from vpr_analytics.analytics import fusion
from vpr_analytics.analytics.evidence import add_evidence_steps, whole_split
from vpr_analytics.analytics.recommend import Candidate, make_plan, pick, selection_key
from vpr_analytics.analytics.recommend_families import (
    SWITCHHIT,
    MpfFamily,
    SwitchHitFamily,
    grid,
    load_data,
    parse_families,
    recommend,
)
from vpr_analytics.analytics.switchhit import decide, ranking_keys, runs_frame, switchhit_decisions
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError
from vpr_analytics.ingest.core import TechniqueMatrix, ingest
from vpr_analytics.ingest.ground_truth import GroundTruth
from vpr_analytics.settings import RecommendSettings, SwitchHitSettings


def _complementary(rng: np.random.Generator, n_q: int = 96, n_r: int = 32) -> tuple[dict[str, np.ndarray], list]:
    """a, b, c each right on ~60 % of the queries, failing independently to its own decoy ref (the
    GT ref keeps a clear second place), so fusing the three is right almost always; d and e are
    noise. The truly better ensemble is fuse:a+b+c."""
    gt = [[q % n_r] for q in range(n_q)]
    mats = {}
    for t in ("a", "b", "c"):
        m = rng.random((n_q, n_r)) * 0.3
        m[np.arange(n_q), np.arange(n_q) % n_r] += 0.6
        fails = rng.random(n_q) < 0.4
        decoy = (np.arange(n_q) % n_r + rng.integers(1, n_r, n_q)) % n_r
        m[np.flatnonzero(fails), decoy[fails]] += 0.9
        mats[t] = m.astype(np.float32)
    for t in ("d", "e"):
        mats[t] = rng.random((n_q, n_r)).astype(np.float32)
    return mats, gt


@pytest.fixture
def better_lake(tmp_path):
    mats, gt = _complementary(np.random.default_rng(3))
    return build_lake(tmp_path / "lake", "syn", mats, gt)


def _independent_best_single(correct: dict[str, np.ndarray], query_ids: np.ndarray, k: int) -> np.ndarray:
    """Per contiguous fold (numpy.array_split of the ascending ids), the technique with the most
    correct training queries (ties: name), deciding the fold's queries."""
    order = np.argsort(query_ids)
    pooled = np.zeros(query_ids.size, dtype=bool)
    for block in np.array_split(order, k):
        held = np.zeros(query_ids.size, dtype=bool)
        held[block] = True
        best = sorted(correct, key=lambda t: (-int(correct[t][~held].sum()), t))[0]
        pooled[held] = correct[best][held]
    return pooled


def _outcomes(eng: Engine, dataset: str) -> tuple[dict[str, np.ndarray], np.ndarray]:
    rows = eng.query("SELECT technique, query_id, correct FROM outcomes WHERE dataset = $d ORDER BY technique, query_id",
                     {"d": dataset})
    ids = np.unique(rows["query_id"].to_numpy())
    return ({t: part.sort("query_id")["correct"].to_numpy().astype(bool)
             for (t,), part in rows.partition_by("technique", as_dict=True).items()}, ids)


def test_truly_better_ensemble_is_recommended(better_lake):
    with Engine(better_lake.root) as eng:
        rec = recommend(eng, "syn", RecommendSettings())
    assert rec.final_pick.name == "fuse:a+b+c"
    assert rec.final_pick.cost == 3
    # honestly better than best single, and significantly so
    assert rec.recommended.n_correct > rec.best_single.n_correct
    assert rec.comparison["significant"]
    assert rec.comparison["n_first_only"] > rec.comparison["n_second_only"]
    # the pooled outcomes are the folds' picks deciding their folds
    assert rec.recommended.n_correct == sum(f.held_out_n_correct for f in rec.recommended.folds)
    assert sum(f.held_out_n_queries for f in rec.recommended.folds) == rec.n_queries
    assert any("switchfuse left out" in n for n in rec.notes)  # no technique of the default units


def test_all_random_shows_the_optimism(tmp_path):
    # 6 techniques of pure noise over 4 refs, one GT ref each: chance is 1/4 for every candidate
    rng = np.random.default_rng(11)
    n_q, n_r = 160, 4
    mats = {f"t{i}": rng.random((n_q, n_r)).astype(np.float32) for i in range(6)}
    lake = build_lake(tmp_path / "lake", "noise", mats, [[int(rng.integers(n_r))] for _ in range(n_q)])
    with Engine(lake.root) as eng:
        rec = recommend(eng, "noise", RecommendSettings())
    from vpr_analytics.analytics.significance import wilson

    honest = rec.recommended.n_correct / n_q
    low, high = wilson(rec.recommended.n_correct, n_q)
    assert low <= 0.25 <= high, honest  # the honest estimate is near chance
    in_sample = rec.final_in_sample_n_correct / n_q
    chance_high = float(wilson(40, n_q)[1])  # the upper Wilson bound of an exactly-chance 40/160
    assert in_sample > chance_high  # the best of ~300 in-sample looks better than chance
    assert rec.final_in_sample_n_correct - rec.recommended.n_correct >= 10  # optimism, in queries


def test_best_single_equals_an_independent_computation(better_lake):
    with Engine(better_lake.root) as eng:
        rec = recommend(eng, "syn", RecommendSettings(families="single,fusion"))
        correct, ids = _outcomes(eng, "syn")
    np.testing.assert_array_equal(rec.best_single.correct, _independent_best_single(correct, ids, 4))
    assert all(f.family == "single" for f in rec.best_single.folds)


def test_plan_keeps_inner_folds_inside_the_training_queries():
    ids = np.arange(3, 50) * 2
    plan = make_plan(ids, RecommendSettings(folds=4))
    assert plan.n_fits == 5
    for fit, _, train, test in plan.models():
        if fit < plan.n_folds:
            assert not (train & (plan.outer == fit)).any()  # never trained on the held-out fold
        assert not (train & test).any()
    for fit in range(plan.n_fits):
        tests = [te for f, _, _, te in plan.models() if f == fit]
        np.testing.assert_array_equal(np.sum(tests, axis=0), np.ones(ids.size))  # a partition
    np.testing.assert_array_equal(plan.inner[plan.n_folds], plan.outer)
    with pytest.raises(VprError, match="--folds"):
        make_plan(np.arange(5), RecommendSettings(folds=4))


def test_pick_ties_go_to_lower_cost_then_name():
    names = ["z", "b", "a", "c"]
    costs = np.array([1, 3, 3, 2])
    rank = selection_key(names, costs)
    # z, b, a, c with n_correct 5, 7, 7, 7: the most correct are b, a, c; c costs least
    assert names[pick(np.array([5, 7, 7, 7]), costs, rank)] == "c"
    # 7, 7, 7, 2: a, b tie on cost 3 but z costs 1
    assert names[pick(np.array([7, 7, 7, 2]), costs, rank)] == "z"
    # 1, 7, 7, 2: a and b tie on count and cost; a by name
    assert names[pick(np.array([1, 7, 7, 2]), costs, rank)] == "a"
    assert names[pick(np.array([1, 7, 7, 2]), costs, rank, np.array([True, False, False, True]))] == "c"


def test_numpy_fusion_equals_the_sql_fusion(better_lake):
    with Engine(better_lake.root) as eng:
        data = load_data(eng, "syn", RecommendSettings())
        subsets = [("a", "b"), ("a", "b", "c"), ("c", "d", "e"), ("b", "e")]
        sel = pl.concat([fusion.fixed_selection(data.query_ids, list(s)).with_columns(pl.lit("+".join(s)).alias("system"))
                         for s in subsets])
        fused = fusion.fuse_systems(eng, "syn", sel)
        for s in subsets:
            want = fused.filter(pl.col("system") == "+".join(s)).sort("query_id")["correct"].to_numpy()
            np.testing.assert_array_equal(data.fuse_fixed(data.index(list(s))), want)


def test_in_sample_fit_is_the_stored_analyses(better_lake):
    """Fit F decides like `vpr switchhit` (outer cross-validation) and like MPF on the outer folds."""
    settings = RecommendSettings()
    with Engine(better_lake.root) as eng:
        data = load_data(eng, "syn", settings)
        family = SwitchHitFamily()
        cands = [c for c in family.candidates(data) if c.name in ("switchhit:a>b>c", "switchhit:d>a>e")]
        got = family.decide(data, cands)
        for i, c in enumerate(cands):
            want = switchhit_decisions(eng, "syn", list(c.techniques), SwitchHitSettings(folds=4))
            np.testing.assert_array_equal(got[i, data.plan.n_folds], want["correct"].to_numpy())
        mpf = MpfFamily()
        got = mpf.decide(data, mpf.candidates(data))
        folds = pl.DataFrame({"query_id": data.query_ids.astype(np.int32), "fold": data.plan.outer})
        fused, _ = fusion.mpf(eng, "syn", data.techniques, folds)
        np.testing.assert_array_equal(got[0, data.plan.n_folds], fused.sort("query_id")["correct"].to_numpy())
        for f in range(data.plan.n_folds):  # held-out queries: the same choice as fit F's
            held = data.plan.outer == f
            np.testing.assert_array_equal(got[0, f, held], got[0, data.plan.n_folds, held])


def test_selection_fit_is_vpr_select(better_lake):
    """Fit F of the selection family decides like `vpr select` (argmax, the outer folds); the
    held-out fold's calibrator never saw it (a fold's p changes when its queries' outcomes do not
    enter the training)."""
    from vpr_analytics.analytics import selection
    from vpr_analytics.analytics.recommend_families import SelectionFamily
    from vpr_analytics.settings import SelectSettings

    with Engine(better_lake.root) as eng:
        data = load_data(eng, "syn", RecommendSettings())
        family = SelectionFamily()
        cands = [c for c in family.candidates(data) if c.name in ("select:a+b+c", "select:b+e", "select:c+d")]
        got = family.decide(data, cands)
        prob = selection.probabilities(eng, "syn", data.techniques, SelectSettings(folds=4))
        for i, c in enumerate(cands):
            want = selection.decide(prob, list(c.techniques), SelectSettings(folds=4))["correct"].to_numpy()
            np.testing.assert_array_equal(got[i, data.plan.n_folds], want)
        assert len(family.candidates(data)) == 10 + 10 and {c.cost for c in family.candidates(data)} == {2, 3}


def test_max_cost_and_families(better_lake):
    with Engine(better_lake.root) as eng:
        data = load_data(eng, "syn", RecommendSettings(max_cost=2))
        cands, correct = grid(data, parse_families("all"))
        assert max(c.cost for c in cands) <= 2
        assert {c.family for c in cands} == {"single", "fusion", "selection"}
        assert correct.shape == (len(cands), 5, data.query_ids.size)
        rec = recommend(eng, "syn", RecommendSettings(max_cost=2))
        assert rec.final_pick.cost <= 2
    assert parse_families("voting") == ["single", "voting"]
    with pytest.raises(VprError, match="unknown family 'bogus'"):
        parse_families("fusion,bogus")


def _two_datasets(tmp_path):
    mats, gt = _complementary(np.random.default_rng(5))
    lake = build_lake(tmp_path / "lake", "one", mats, gt)
    g = GroundTruth.from_lists(gt, 32, kind="test", source="test")
    ingest(lake, "two", g, [TechniqueMatrix(t, m, "test", "test matrix") for t, m in mats.items()], source="test")
    return lake


def test_transfer_to_a_copy_is_the_whole_fit(tmp_path):
    lake = _two_datasets(tmp_path)  # "two" is a copy of "one"
    with Engine(lake.root) as eng:
        rec = recommend(eng, "two", RecommendSettings(families="single,switchhit,mpf,selection"), train_dataset="one")
        assert rec.transfer and rec.recommended.folds == []
        one = load_data(eng, "one", RecommendSettings())
        two = load_data(eng, "two", RecommendSettings())
        # SwitchHit fitted on all of one, deciding the copy = the whole-dataset model deciding one itself
        run = ["a", "b", "c"]
        training, test = whole_split(one.query_ids)
        with eng.pipeline("t") as p:
            _, step = add_evidence_steps(p, "one", run, SWITCHHIT.evidence_config(), training, test)
            queries = p.fetch_one(step).rename({"model": "fold"})
        want = decide(ranking_keys(eng, queries, SWITCHHIT), runs_frame([run]), SWITCHHIT)["correct"].to_numpy()
        got = SwitchHitFamily().transfer(one, two, Candidate("switchhit:a>b>c", "switchhit", 3, tuple(run)))
        np.testing.assert_array_equal(got, want)
        # calibrated selection fitted on all of one, deciding the copy = the whole-dataset calibrators on one
        from vpr_analytics.analytics import selection
        from vpr_analytics.analytics.recommend_families import SelectionFamily
        from vpr_analytics.settings import SelectSettings

        prob = selection.probabilities(eng, "one", ["a", "b", "d"], SelectSettings(folds=4))
        got = SelectionFamily().transfer(one, two, Candidate("select:a+b+d", "selection", 3, ("a", "b", "d")))
        from vpr_analytics.analytics.calibration import estimator_values, isotonic_calibrated

        whole, _ = whole_split(one.query_ids)
        values = estimator_values(eng, "one", ["a", "b", "d"], SelectSettings().estimator)
        p = isotonic_calibrated(values, whole, whole).sort("technique", "query_id")["p"].to_numpy().reshape(3, -1)
        want = prob.correct[[0, 1, 2]][p.argmax(axis=0), np.arange(p.shape[1])]
        np.testing.assert_array_equal(got, want)
        # best single: the best technique of one, its outcomes on two
        correct, _ = _outcomes(eng, "two")
        best = sorted(correct, key=lambda t: (-int(correct[t].sum()), t))[0]
        assert rec.best_single_final.name == best
        np.testing.assert_array_equal(rec.best_single.correct, correct[best])


def test_cli_json_fields_and_storage(better_lake, monkeypatch):
    monkeypatch.setenv("VPR_LAKE", str(better_lake.root))
    code, out, err = run(["recommend", "-d", "syn", "--format", "json"])
    assert code == 0, err
    doc = json.loads(out)
    assert doc["recommended"]["held_out_n_correct"] == sum(f["held_out_n_correct"] for f in doc["folds"])
    assert doc["best_single"]["held_out_n_correct"] == sum(f["best_single_held_out_n_correct"] for f in doc["folds"])
    assert doc["final_pick"]["candidate"] == "fuse:a+b+c"
    assert doc["final_pick"]["in_sample_n_correct"] - doc["recommended"]["held_out_n_correct"] == \
        doc["optimism_queries"]
    assert [f["fold"] for f in doc["folds"]] == [0, 1, 2, 3] and all(f["pick"] for f in doc["folds"])
    assert doc["mcnemar"]["n_first_only"] >= 0 and 0 <= doc["mcnemar"]["p_value"] <= 1
    with Engine(better_lake.root) as eng:
        stored = eng.query("SELECT * FROM recommendations WHERE dataset = 'syn'")
        folds = eng.query("SELECT * FROM recommend_folds WHERE dataset = 'syn' AND role = 'pick' ORDER BY fold")
    assert stored["pick"].item() == "fuse:a+b+c"
    assert stored["held_out_n_correct"].item() == doc["recommended"]["held_out_n_correct"]
    assert folds["candidate"].to_list() == [f["pick"] for f in doc["folds"]]
    code, out, err = run(["recommend", "-d", "syn"])
    assert code == 0 and "deploy: fuse:a+b+c" in out and "optimism" in out


@pytest.mark.parametrize("argv, message", [
    (["--families", "nope"], "unknown family 'nope'"),
    (["--max-cost", "0.5"], "--max-cost"),
    (["--train-dataset", "missing"], "unknown dataset 'missing'"),
    (["--folds", "1"], "--folds"),
])
def test_cli_bad_input_leaves_the_lake_unchanged(better_lake, monkeypatch, argv, message):
    monkeypatch.setenv("VPR_LAKE", str(better_lake.root))
    before = every_file(better_lake.root)
    code, out, err = run(["recommend", "-d", "syn", *argv])
    assert code == 1 and err.startswith("Error: ") and message in err and err.count("\n") == 1, err
    assert every_file(better_lake.root) == before


def test_real_spedtest_and_corridor(real_lake):
    with Engine(real_lake.root) as eng:
        for ds in ("spedtest", "corridor"):
            rec = recommend(eng, ds, RecommendSettings())
            correct, ids = _outcomes(eng, ds)
            np.testing.assert_array_equal(rec.best_single.correct, _independent_best_single(correct, ids, 4))
            n = len(correct)
            pairs, triples = n * (n - 1) // 2, n * (n - 1) * (n - 2) // 6
            # 10 singles, 165 fusions, 5 votes, 165 selections, 360 SwitchHit runs, SwitchFuse, MPF
            assert len(rec.candidates) == n + 2 * (pairs + triples) + 5 + 3 * triples + 2 == 707
            assert rec.recommended.n_correct == sum(f.held_out_n_correct for f in rec.recommended.folds)
