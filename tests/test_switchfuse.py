"""SwitchFuse (SPEC 5) end to end on small lakes, against the plain-Python references of
SwitchHit (tests/reference/switchhit.py) and fusion (tests/reference/fusion.py)."""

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
from reference import fusion as ref_fusion
from reference import switchhit as ref_switchhit

from vpr_analytics.analytics.folds import assign_folds
from vpr_analytics.analytics.switchfuse import switchfuse, write_switchfuse
from vpr_analytics.analytics.switchhit import SwitchHitConfig, switchhit_decisions
from vpr_analytics.analytics.units import Unit
from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError


def _rows(eng: Engine, dataset: str) -> dict[str, list[ref_switchhit.Row]]:
    frame = eng.query("SELECT technique, query_id, top1_ref_id, top1_score, top2_score, correct FROM outcomes "
                      "WHERE dataset = $d ORDER BY technique, query_id", {"d": dataset})
    out: dict[str, list[ref_switchhit.Row]] = {}
    for r in frame.iter_rows(named=True):
        out.setdefault(r["technique"], []).append(ref_switchhit.Row(r["query_id"], r["top1_ref_id"], r["top1_score"],
                                                                    r["top2_score"], r["correct"]))
    return out


def _expected(eng: Engine, dataset: str, matrices, gt, units: list[Unit], config: SwitchHitConfig, mpf_size: int):
    """n_correct per system and per-query picks/fusion, from the references only."""
    data = _rows(eng, dataset)
    q = len(gt)
    picks = {u.name: [d["chosen"] for d in ref_switchhit.switchhit(data, list(u.techniques), config)] for u in units}
    union = list(dict.fromkeys(t for u in units for t in u.techniques))
    union_dec = ref_switchhit.switchhit(data, union, config)
    selection = {i: [picks[u.name][i] for u in units] for i in range(q)}
    fused = ref_fusion.fuse(matrices, selection, gt)
    folds = assign_folds(np.arange(q), config.folds, config.fold_order, config.seed)
    correct = {t: np.array([r.correct for r in data[t]]) for t in union}
    choice = ref_fusion.mpf_choice(correct, folds, mpf_size)
    mpf = ref_fusion.fuse(matrices, {i: choice[int(f)] for i, f in enumerate(folds)}, gt)
    fuse_all = ref_fusion.fuse(matrices, {i: union for i in range(q)}, gt)
    n_correct = {
        "switchfuse": sum(v[2] for v in fused.values()),
        **{f"switchhit_{u.name}": sum(d["correct"] for d in ref_switchhit.switchhit(data, list(u.techniques), config))
           for u in units},
        "switchhit_union": sum(d["correct"] for d in union_dec),
        "mpf": sum(v[2] for v in mpf.values()),
        "fuse_all": sum(v[2] for v in fuse_all.values()),
        **{t: int(correct[t].sum()) for t in union},
    }
    return n_correct, picks, fused, folds


@st.composite
def switchfuse_cases(draw):
    q, r = draw(st.integers(8, 14)), draw(st.integers(3, 5))
    names = ["t0", "t1", "t2", "t3"]
    grid = st.integers(0, 20).map(lambda v: v / 20)
    matrices = {t: np.array(draw(st.lists(st.lists(grid, min_size=r, max_size=r), min_size=q, max_size=q)),
                            dtype=np.float32) for t in names}
    gt = [[draw(st.integers(0, r - 1))] for _ in range(q)]
    first = draw(st.permutations(names))
    second = draw(st.permutations(names))
    units = [Unit("u1", tuple(first[: draw(st.integers(1, 3))])), Unit("u2", tuple(second[: draw(st.integers(2, 4))]))]
    config = SwitchHitConfig(threshold=draw(st.sampled_from([0.3, 0.5, 0.7])), folds=draw(st.integers(2, 3)),
                             order=draw(st.sampled_from(["complementarity", "sequential"])),
                             reference=draw(st.sampled_from(["primary", "current"])))
    return matrices, gt, units, config, draw(st.integers(1, 3))


@pytest.mark.filterwarnings("ignore::vpr_analytics.analytics.metrics.UndefinedMetricWarning")
@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(switchfuse_cases())
def test_switchfuse_matches_references(case):
    matrices, gt, units, config, mpf_size = case
    with tempfile.TemporaryDirectory() as tmp:
        lake = build_lake(Path(tmp) / "lake", "sf", matrices, gt)
        with Engine(lake.root) as eng:
            result = switchfuse(eng, "sf", units, config, mpf_size=mpf_size)
            n_correct, picks, fused, folds = _expected(eng, "sf", matrices, gt, units, config, mpf_size)
    # unit selection: SwitchHit's procedure, as the reference decides it
    for u in units:
        assert result.decisions[u.name].to_list() == picks[u.name], u
    assert result.decisions["fold"].to_list() == folds.tolist()
    got = [(r["fused_ref_id"], r["fused_score"], r["correct"]) for r in result.decisions.iter_rows(named=True)]
    assert got == [fused[i] for i in range(len(gt))]
    assert dict(result.summary.select("system", "n_correct").iter_rows()) == n_correct
    assert result.summary["system"].to_list()[:5] == ["switchfuse", "switchhit_u1", "switchhit_u2", "switchhit_union",
                                                      "mpf"]


def _small_lake(make_lake):
    rng = np.random.default_rng(7)
    mats = {t: rng.random((12, 6)).astype(np.float32) for t in ("hog", "calc", "netvlad", "cohog")}
    for i in range(12):  # make netvlad right on most queries, with a margin
        mats["netvlad"][i, i % 6] += 0.8 * (i % 4 != 0)
    return make_lake("small", mats, [[i % 6] for i in range(12)])


def test_unit_selection_is_switchhit(make_lake):
    lake = _small_lake(make_lake)
    units = [Unit("a", ("hog", "netvlad", "calc")), Unit("b", ("cohog", "calc"))]
    for order in ("complementarity", "sequential"):
        config = SwitchHitConfig(folds=3, order=order)
        with Engine(lake.root) as eng:
            result = switchfuse(eng, "small", units, config)
            for u in units:
                dec = switchhit_decisions(eng, "small", list(u.techniques), config)
                assert result.decisions[u.name].to_list() == dec["chosen"].to_list()
                assert result.summary.filter(pl.col("system") == f"switchhit_{u.name}")["n_correct"].item() == \
                    dec["correct"].sum()
                assert result.decisions["fold"].to_list() == dec["fold"].to_list()
        # the fused set is the picks, duplicates removed
        for row in result.decisions.iter_rows(named=True):
            assert row["n_fused"] == len({row["a"], row["b"]})


def test_missing_techniques_are_noted_and_skipped(make_lake):
    lake = _small_lake(make_lake)
    units = [Unit("a", ("hog", "amosnet", "netvlad"), 3), Unit("b", ("cohog",), 4)]
    with Engine(lake.root) as eng:
        result = switchfuse(eng, "small", units, SwitchHitConfig(folds=3))
    assert [u.techniques for u in result.units] == [("hog", "netvlad"), ("cohog",)]
    assert "unit a: skipping technique(s) amosnet, not in the dataset" in result.notes
    assert set(result.decisions["b"].to_list()) == {"cohog"}
    # systems: the units' techniques only, by id
    assert result.summary["system"].to_list() == ["switchfuse", "switchhit_a", "switchhit_b", "switchhit_union", "mpf",
                                                  "fuse_all", "cohog", "hog", "netvlad"]
    with Engine(lake.root) as eng, pytest.raises(VprError, match="line 9: unit 'c' has none of its techniques"):
        switchfuse(eng, "small", [*units, Unit("c", ("amosnet", "alexnet_vpr"), 9)], SwitchHitConfig(folds=3),
                   source="my.toml")


def test_results_are_written_to_the_lake(make_lake):
    lake = _small_lake(make_lake)
    with Engine(lake.root) as eng:
        result = switchfuse(eng, "small", [Unit("a", ("hog", "netvlad")), Unit("b", ("calc", "cohog"))],
                            SwitchHitConfig(folds=3))
        write_switchfuse(lake, result)
        eng.refresh()
        dec = eng.query("SELECT * FROM switchfuse_decisions ORDER BY query_id")
        sel = eng.query("SELECT * FROM switchfuse_selections ORDER BY query_id, unit_index")
        summary = eng.query("SELECT system, n_correct, params FROM switchfuse_summary")
        choice = eng.query("SELECT * FROM switchfuse_mpf_choice")
        outcomes = eng.query("SELECT system, count(*) AS n, sum(CAST(correct AS INTEGER)) AS n_correct "
                             "FROM switchfuse_outcomes GROUP BY system")
    assert dec.height == 12 and sel.height == 24 and choice.height == 3 * 3
    # 6 ensemble systems + 4 techniques, 12 queries each, correct counts as in the summary
    assert dict(outcomes.select("system", "n").iter_rows()) == {s: 12 for s in result.summary["system"]}
    assert dict(outcomes.select("system", "n_correct").iter_rows()) == dict(
        result.summary.select("system", "n_correct").iter_rows())
    assert dec["fused_ref_id"].to_list() == result.decisions["fused_ref_id"].to_list()
    assert dec["rescue_status"].to_list() == result.rescue["status"].to_list()
    assert set(summary["system"].to_list()) == set(result.summary["system"].to_list())
    assert '"order": "complementarity"' in summary["params"][0]


def test_cli_switchfuse(make_lake, tmp_path):
    lake = _small_lake(make_lake)
    units = tmp_path / "units.toml"
    units.write_text('[units]\nfirst = ["netvlad", "hog"]\nsecond = ["calc", "cohog", "amosnet"]\n')
    base = ["--lake", str(lake.root), "switchfuse", "--dataset", "small", "--units", str(units), "--folds", "3"]
    runner = CliRunner()
    res = runner.invoke(cli, [*base, "--format", "csv"])
    assert res.exit_code == 0, res.output
    lines = res.stdout.strip().splitlines()
    assert lines[0] == "system,n_correct,accuracy,auc_pr,ep"
    assert [line.split(",")[0] for line in lines[1:]] == ["switchfuse", "switchhit_first", "switchhit_second",
                                                          "switchhit_union", "mpf", "fuse_all", "calc", "cohog",
                                                          "hog", "netvlad"]
    assert "skipping technique(s) amosnet" in res.stderr
    res = runner.invoke(cli, [*base, "--decisions", "--format", "csv", "--unit-order", "sequential"])
    assert res.exit_code == 0, res.output
    lines = res.stdout.strip().splitlines()
    assert lines[0] == "query_id,fold,first,second,fused_ref_id,fused_score,correct" and len(lines) == 13
    res = runner.invoke(cli, [*base, "--rescue", "--format", "csv"])
    assert res.exit_code == 0, res.output
    rows = [line.split(",") for line in res.stdout.strip().splitlines()]
    assert rows[0] == ["status", "n_queries", "share"] and [r[0] for r in rows[1:]] == ["rescued", "lost", "kept", "missed"]
    assert sum(int(r[1]) for r in rows[1:]) == 12
    res = runner.invoke(cli, [*base, "--rescue", "--list", "--format", "csv"])
    assert res.exit_code == 0, res.output
    assert res.stdout.startswith("query_id,fold,status,first,second,")


def test_cli_switchfuse_bad_units_file(make_lake, tmp_path):
    lake = _small_lake(make_lake)
    units = tmp_path / "units.toml"
    units.write_text('[units]\nfirst = ["netvlad", "hog"]\nsecond = []\n')
    res = CliRunner().invoke(cli, ["--lake", str(lake.root), "switchfuse", "--dataset", "small", "--units", str(units)])
    assert res.exit_code != 0
    assert isinstance(res.exception, VprError)
    assert str(res.exception) == f"{units}: line 3: unit 'second': is empty; list at least one technique id"
