"""The leaderboard (docs/methods.md §14) and the views it reads (system_outcomes and the latest-run
views): hand-worked cases, every family on a small lake, the CLI, and the real SPEDTEST and
Corridor matrices against an independent computation from the stored per-query outcomes
(numpy counts, scipy's binomtest, Holm written out)."""

from __future__ import annotations

import csv
import io
import math
import shutil
from pathlib import Path

import duckdb
import numpy as np
import polars as pl
import pytest
from click.testing import CliRunner
from reference.complementarity import holm
from scipy.stats import binomtest
from test_complementarity import one_hot

from vpr_analytics.analytics.leaderboard import COLUMNS, best_reference, leaderboard
from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError
from vpr_analytics.lake import Lake, Manifest, tables_with_dataset
from vpr_analytics.report.sections.findings import best_per_family
from vpr_analytics.schema import schema


def run(lake, *args):
    return CliRunner().invoke(cli, ["--lake", str(lake.root), *args])


def rows(res) -> list[dict]:
    return list(csv.DictReader(io.StringIO(res.stdout)))


@pytest.fixture
def toy(make_lake):
    # 6 queries, GT q -> q. a right on q0..q4 (5 of 6), b on q0, q1 (2), c on q5 (1)
    gt = [[i] for i in range(6)]
    return make_lake("toy", {"a": one_hot([0, 1, 2, 3, 4, 0], 6), "b": one_hot([0, 1, 0, 0, 0, 0], 6),
                             "c": one_hot([1, 0, 0, 0, 0, 5], 6)}, gt)


def test_hand_worked_techniques(toy):
    with Engine(toy.root) as eng:
        ref = best_reference(eng, "toy")
        board = leaderboard(eng, "toy")
    assert (ref.technique, ref.n_correct, ref.n_queries) == ("a", 5, 6)
    assert board.columns == COLUMNS
    assert board["system"].to_list() == ["a", "b", "c"]  # accuracy 5/6, 2/6, 1/6
    a, b, c = board.iter_rows(named=True)
    # the reference against itself: no discordant query, Z 0, p 1, left out of the Holm family
    assert (a["n_sf"], a["n_fs"], a["z"], a["p"], a["p_holm"], a["significant"]) == (0, 0, 0.0, 1.0, 1.0, False)
    # b vs a: N_sf = 0, N_fs = 3 (q2, q3, q4): Z = -3 / sqrt(3) = -1.732; p = 2 * P(X <= 0 | 3) = 2/8 = 0.25
    assert (b["n_sf"], b["n_fs"], b["delta_queries"]) == (0, 3, -3)
    assert b["z"] == pytest.approx(-math.sqrt(3)) and b["p"] == pytest.approx(0.25)
    # c vs a: N_sf = 1 (q5), N_fs = 5 (q0..q4): Z = -4 / sqrt(6) = -1.633; p = 2 * (1 + 6) / 64 = 0.21875
    assert (c["n_sf"], c["n_fs"]) == (1, 5)
    assert c["z"] == pytest.approx(-4 / math.sqrt(6)) and c["p"] == pytest.approx(0.21875)
    # Holm over the 2 comparisons: 2 * 0.21875 = 0.4375 for c, max(0.4375, 1 * 0.25) = 0.4375 for b
    assert b["p_holm"] == pytest.approx(0.4375) and c["p_holm"] == pytest.approx(0.4375)
    assert not b["significant"] and b["z_significant"] is False
    # Wilson 95 % of 5 / 6 (scipy's binomtest(5, 6).proportion_ci(method="wilson"))
    ci = binomtest(5, 6).proportion_ci(method="wilson")
    assert (a["accuracy_low"], a["accuracy_high"]) == pytest.approx((ci.low, ci.high))
    assert a["delta"] == 0.0 and b["delta"] == pytest.approx(2 / 6 - 5 / 6)
    assert set(board["cost"].to_list()) == {1.0} and set(board["reference"].to_list()) == {"a"}


def test_ties_go_to_the_lower_id(make_lake):
    lake = make_lake("tie", {"z": one_hot([0, 1, 0], 3), "y": one_hot([0, 1, 0], 3), "x": one_hot([0, 0, 0], 3)},
                     [[0], [1], [2]])
    with Engine(lake.root) as eng:
        board = leaderboard(eng, "tie")
    assert board["reference"][0] == "y" and board["system"].to_list() == ["y", "z", "x"]


def test_every_family_on_a_small_lake(make_lake):
    rng = np.random.default_rng(3)
    q = 24
    techs = ["alexnet_vpr", "amosnet", "calc", "cohog", "hog", "hybridnet", "netvlad", "regionvlad"]
    mats = {}
    for i, t in enumerate(techs):
        m = rng.random((q, q)).astype(np.float32)
        m[np.arange(q), np.arange(q)] += 0.2 + 0.08 * i
        mats[t] = m
    lake = make_lake("small", mats, [[i] for i in range(q)])
    for args in (["switchhit", "-d", "small", "-t", "netvlad,amosnet,cohog"], ["switchfuse", "-d", "small"],
                 ["fuse", "-d", "small", "-t", "hog,cohog"], ["vote", "-d", "small", "-t", "hog,cohog,netvlad"],
                 ["vote", "-d", "small", "-t", "hog,cohog,netvlad,amosnet", "--scheme", "plurality,borda"]):
        res = run(lake, *args)
        assert res.exit_code == 0, (args, res.output)
    with Engine(lake.root) as eng:
        board = leaderboard(eng, "small")
        latest = leaderboard(eng, "small", latest=True)
        runs = eng.query("SELECT * FROM system_runs WHERE dataset = 'small'")
        per_system = eng.query("SELECT family, system, count(*) AS n FROM system_outcomes_latest "
                               "GROUP BY ALL ORDER BY ALL")
    families = set(board["family"])
    assert families == {"technique", "switchhit", "switchfuse", "fusion", "voting"}
    systems = set(board["system"])
    assert {"switchhit:netvlad+amosnet+cohog", "switchfuse", "switchhit_seasonal", "switchhit_union", "mpf",
            "fuse_all", "fuse:hog+cohog", "plurality", "irv", *techs} <= systems
    # 8 techniques + 1 SwitchHit + 7 SwitchFuse systems + 1 fusion + 8 schemes (3 voters) + 2 schemes (4 voters)
    assert board.height == 8 + 1 + 7 + 1 + 8 + 2
    # each system's latest run only: plurality and borda of the 4-voter run replace the 3-voter ones
    assert latest.height == board.height - 2
    assert latest.filter(pl.col("system") == "plurality")["cost"].to_list() == [4.0]
    assert (per_system["n"] == q).all()  # the latest view never counts a query twice
    assert runs.filter(pl.col("latest")).height == latest.height
    # sorted: accuracy desc, cost asc, name
    keys = list(zip((-board["accuracy"]).to_list(), board["cost"].to_list(), board["system"].to_list(), strict=True))
    assert keys == sorted(keys)
    assert (board["n_queries"] == q).all()
    assert board.filter(pl.col("family") == "voting")["cost"].to_list() == \
        [float(n) for n in board.filter(pl.col("family") == "voting")["n_techniques"].to_list()]
    sh = board.filter(pl.col("system") == "switchhit:netvlad+amosnet+cohog").row(0, named=True)
    assert 1 <= sh["cost"] <= 3 and sh["n_techniques"] == 3
    sf = board.filter(pl.col("system") == "switchfuse").row(0, named=True)
    assert 3 <= sf["cost"] <= 8 and sf["n_techniques"] == 8  # at least one technique per unit, at most all
    best = best_per_family(board)
    assert best["family"].to_list() == ["switchhit", "switchfuse", "fusion", "voting"]
    # a family filter keeps the reference's row; Holm runs over the rows shown
    with Engine(lake.root) as eng:
        only = leaderboard(eng, "small", families=["voting"])
        assert set(only["family"]) == {"voting", "technique"} and only.filter(pl.col("family") == "technique").height == 1
        votes = only.filter(pl.col("family") == "voting")  # the Holm family: the rows shown but the reference
        assert votes["p_holm"].to_list() == pytest.approx(holm(votes["p"].to_list()))
        with pytest.raises(VprError, match="no system of family 'nope'"):
            leaderboard(eng, "small", families=["nope"])


def test_views_in_the_lake_duckdb_file(toy):
    assert run(toy, "fuse", "-d", "toy", "-t", "a,b").exit_code == 0
    con = duckdb.connect(str(toy.root / "lake.duckdb"), read_only=True)
    try:
        got = con.sql("SELECT family, system, count(*) AS n, sum(cost) AS cost FROM system_outcomes "
                      "GROUP BY ALL ORDER BY ALL").fetchall()
        latest = con.sql("SELECT count(*) FROM system_outcomes_latest").fetchall()[0]
        names = {r[0] for r in con.sql("SELECT view_name FROM duckdb_views() WHERE NOT internal").fetchall()}
    finally:
        con.close()
    assert got == [("fusion", "fuse:a+b", 6, 12), ("technique", "a", 6, 6), ("technique", "b", 6, 6),
                   ("technique", "c", 6, 6)]
    assert latest == (24,)
    assert {"system_outcomes", "system_runs", "system_outcomes_latest", "vote_decisions_latest",
            "vote_summary_latest", "switchhit_decisions_latest", "fuse_decisions_latest", "outcomes"} <= names


def test_registering_over_a_derived_view_is_refused(toy):
    with Engine(toy.root) as eng, pytest.raises(VprError, match="name of a derived view"):
        eng.register("system_outcomes", pl.DataFrame({"x": [1]}))


def test_cli_leaderboard(toy):
    res = run(toy, "leaderboard", "-d", "toy", "--format", "csv")
    assert res.exit_code == 0, res.output
    out = rows(res)
    assert list(out[0]) == COLUMNS and [r["system"] for r in out] == ["a", "b", "c"]
    assert float(out[1]["p_holm"]) == pytest.approx(0.4375)
    assert "no stored ensemble run" in res.stderr
    table = run(toy, "leaderboard", "-d", "toy")
    assert table.exit_code == 0 and "0.4375" in table.stdout and "0.8333" in table.stdout
    picked = run(toy, "leaderboard", "-d", "toy", "--columns", "system,p", "--format", "csv")
    assert picked.stdout.splitlines()[0] == "system,p"
    bad = run(toy, "leaderboard", "-d", "nowhere")
    assert bad.exit_code != 0 and "unknown dataset 'nowhere'" in str(bad.exception)
    bad = run(toy, "leaderboard", "-d", "toy", "--columns", "zz")
    assert bad.exit_code != 0 and "--columns: no column 'zz'" in str(bad.exception)


# --- the real SPEDTEST and Corridor matrices ----------------------------------------------------------

DATASETS = ["spedtest", "corridor"]


@pytest.fixture(scope="module")
def analysed(real_lake, tmp_path_factory) -> Lake:
    """A copy of the real lake with every analysis of the pipeline run on both datasets."""
    from vpr_analytics.pipeline import run_analyses

    target = tmp_path_factory.mktemp("leaderboard-real") / "lake"
    shutil.copytree(real_lake.root, target, ignore=shutil.ignore_patterns(".lock"))
    copy = Lake(target)
    with copy.transaction() as tx:  # start from no stored result
        for table in tables_with_dataset():
            if schema(table).kind == "result":
                for ds in DATASETS:
                    tx.replace(table, dataset=ds)
    for ds in DATASETS:
        assert run_analyses(target, ds) == []
    return Lake(target)


def _stored(root: Path, table: str) -> pl.DataFrame:
    """Every committed row of a lake table, read from its Parquet files (partition columns from the path)."""
    files = [str(root / f) for f in Manifest.read(root).table_files(table)]
    if not files:
        return pl.DataFrame()
    return pl.read_parquet(files, hive_partitioning=True)


def independent(root: Path, dataset: str) -> tuple[str, dict[tuple[str, str, str], dict]]:
    """Per system run: (family, system, run) -> counts, Z, scipy's p and Holm's p, computed here
    from the stored per-query outcomes, against the best technique (highest accuracy, ties by id)."""
    def on(frame: pl.DataFrame) -> pl.DataFrame:
        return frame.filter(pl.col("dataset").cast(pl.String) == dataset)

    outcomes = on(_stored(root, "outcomes"))
    systems: dict[tuple[str, str, str], tuple[np.ndarray, np.ndarray, float]] = {}  # query ids, correct, cost
    for (tech,), part in outcomes.sort("query_id").group_by(["technique"]):
        systems[("technique", tech, tech)] = (part["query_id"].to_numpy(), part["correct"].to_numpy(), 1.0)
    decisions = on(_stored(root, "switchhit_decisions"))
    for (run, combo), part in decisions.sort("query_id").group_by(["run", "combination"]):
        systems[("switchhit", f"switchhit:{combo}", run)] = (part["query_id"].to_numpy(), part["correct"].to_numpy(),
                                                             float(part["techniques_run"].mean()))
    selected = on(_stored(root, "selection_decisions"))
    for (run, mode, combo), part in selected.sort("query_id").group_by(["run", "mode", "combination"]):
        systems[("selection", f"select_{mode}:{combo}", run)] = (part["query_id"].to_numpy(),
                                                                 part["correct"].to_numpy(),
                                                                 float(part["techniques_run"].mean()))
    votes, meta = on(_stored(root, "vote_decisions")), on(_stored(root, "vote_summary"))
    voters = {(r["run"], r["scheme"]): r["n_voters"] for r in meta.iter_rows(named=True)}
    for (run, scheme), part in votes.sort("query_id").group_by(["run", "scheme"]):
        systems[("voting", scheme, run)] = (part["query_id"].to_numpy(), part["correct"].to_numpy(),
                                            float(voters[(run, scheme)]))
    fused, fuse_runs = on(_stored(root, "fuse_decisions")), on(_stored(root, "fuse_runs"))
    combos = {r["run"]: r["combination"] for r in fuse_runs.iter_rows(named=True)}
    for (run,), part in fused.sort("query_id").group_by(["run"]):
        systems[("fusion", f"fuse:{combos[run]}", run)] = (part["query_id"].to_numpy(), part["correct"].to_numpy(),
                                                           float(part["n_fused"].mean()))
    sf, sf_summary = on(_stored(root, "switchfuse_outcomes")), on(_stored(root, "switchfuse_summary"))
    sf_run = sf_summary["run"][0]
    techniques = set(outcomes["technique"].to_list())
    for (system,), part in sf.sort("query_id").group_by(["system"]):
        if system in techniques:
            continue
        family = "switchfuse" if system == "switchfuse" else "fusion" if system in ("mpf", "fuse_all") else "switchhit"
        systems[(family, system, sf_run)] = (part["query_id"].to_numpy(), part["correct"].to_numpy(),
                                             float(part["cost"].mean()))
    accuracy = {k[1]: v[1].mean() for k, v in systems.items() if k[0] == "technique"}
    reference = sorted(accuracy, key=lambda t: (-accuracy[t], t))[0]
    ref_ids, ref_correct, _ = systems[("technique", reference, reference)]
    ref_by_query = dict(zip(ref_ids.tolist(), ref_correct.tolist(), strict=True))
    out = {}
    for key, (ids, correct, cost) in systems.items():
        other = np.array([ref_by_query[i] for i in ids.tolist()])
        sf_n = int(np.sum(correct & ~other))
        fs_n = int(np.sum(~correct & other))
        z = (sf_n - fs_n) / math.sqrt(sf_n + fs_n) if sf_n + fs_n else 0.0
        p = binomtest(sf_n, sf_n + fs_n, 0.5).pvalue if sf_n + fs_n else 1.0
        out[key] = {"n_correct": int(correct.sum()), "n_queries": len(ids), "n_sf": sf_n, "n_fs": fs_n, "z": z,
                    "p": float(p), "cost": cost, "accuracy": float(correct.mean())}
    family = [k for k in out if k != ("technique", reference, reference)]
    for k, adjusted in zip(family, holm([out[k]["p"] for k in family]), strict=True):
        out[k]["p_holm"] = adjusted
    out[("technique", reference, reference)]["p_holm"] = 1.0
    return reference, out


@pytest.mark.slow
@pytest.mark.parametrize("dataset", DATASETS)
def test_real_leaderboard_equals_an_independent_computation(analysed, dataset):
    reference, want = independent(analysed.root, dataset)
    with Engine(analysed.root) as eng:
        board = leaderboard(eng, dataset)
    assert board["reference"][0] == reference
    got = {(r["family"], r["system"], r["run_id"]): r for r in board.iter_rows(named=True)}
    assert set(got) == set(want)
    assert {k[0] for k in got} == {"technique", "switchhit", "switchfuse", "selection", "fusion", "voting"}
    for key, w in want.items():
        g = got[key]
        assert (g["n_correct"], g["n_queries"], g["n_sf"], g["n_fs"]) == (w["n_correct"], w["n_queries"], w["n_sf"],
                                                                          w["n_fs"]), key
        assert g["z"] == pytest.approx(w["z"], abs=1e-12), key
        assert g["p"] == pytest.approx(w["p"], rel=1e-9, abs=1e-300), key
        assert g["p_holm"] == pytest.approx(w["p_holm"], rel=1e-9, abs=1e-300), key
        assert g["significant"] == (w["p_holm"] < 0.05), key
        assert g["cost"] == pytest.approx(w["cost"]), key
        ci = binomtest(w["n_correct"], w["n_queries"]).proportion_ci(method="wilson")
        assert (g["accuracy_low"], g["accuracy_high"]) == pytest.approx((ci.low, ci.high), abs=1e-12), key
    order = [(-w["accuracy"], w["cost"], k[1]) for k in got for w in [want[k]]]
    assert order == sorted(order)


@pytest.mark.slow
@pytest.mark.parametrize("dataset", DATASETS)
def test_real_findings_state_the_same_verdicts(analysed, dataset):
    from vpr_analytics.report.build import build_sections
    from vpr_analytics.report.data import ReportData
    from vpr_analytics.report.items import TextItem

    reference, want = independent(analysed.root, dataset)
    with Engine(analysed.root) as eng:
        sections = build_sections(ReportData(eng, analysed, [dataset]))
    assert sections[0].id == "findings"
    text = next(i for i in sections[0].items if isinstance(i, TextItem) and i.name == "findings-summary")
    lines = {line.attrs.get("family"): line for line in text.lines if "family" in line.attrs}
    assert lines["technique"].attrs["system"] == reference
    n_best = want[("technique", reference, reference)]["n_correct"]
    assert text.lines[0].text.startswith(f"Best single technique: {reference}, {n_best} of")
    any_beats = False
    for family in ("switchhit", "switchfuse", "fusion", "voting"):
        members = [(k, w) for k, w in want.items() if k[0] == family]
        key, best = sorted(members, key=lambda kw: (-kw[1]["accuracy"], kw[1]["cost"], kw[0][1], kw[0][2]))[0]
        line = lines[family]
        assert (line.attrs["system"], line.attrs["run"]) == (key[1], key[2])
        d = best["n_correct"] - want[("technique", reference, reference)]["n_correct"]
        beats = d > 0 and best["p_holm"] < 0.05
        any_beats |= beats
        expected = ("beats" if beats else "not-significant" if d > 0 else "ties" if d == 0
                    else "loses-significantly" if best["p_holm"] < 0.05 else "loses")
        assert line.attrs["verdict"] == expected, line.text
        assert (f"beats {reference} by {d} queries" in line.text) == beats
        assert f"p_holm = {best['p_holm']:.2g}" in line.text
    last = text.lines[-1]
    assert last.attrs["verdict"] == ("ensembles-beat" if any_beats else "no-ensemble-beats")
