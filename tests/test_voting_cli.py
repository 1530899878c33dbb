"""`vpr vote` on a small lake (columns, result tables, errors) and on the real SPEDTEST / Corridor data."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest
from click.testing import CliRunner
from reference import voting as ref
from reference.complementarity import holm

from vpr_analytics.analytics.voting import ALL_SCHEMES, THESIS_SCHEMES, VoteConfig, vote_decisions
from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine

HEAD = ["scheme", "n_correct", "accuracy", "auc_pr", "ep", "condorcet_winner_share"]
T8 = "alexnet_vpr,amosnet,calc,cohog,hog,hybridnet,netvlad,regionvlad"


def run(lake, *args):
    return CliRunner().invoke(cli, ["--lake", str(lake.root), "vote", *args], catch_exceptions=False)


def rows(output: str) -> list[dict]:
    return list(csv.DictReader(io.StringIO(output)))


@pytest.fixture
def small_lake(make_lake):
    rng = np.random.default_rng(5)
    n_q, n_r = 12, 6
    gt = [[q % n_r] for q in range(n_q)]
    mats = {}
    for t in ("a", "b", "c"):
        m = rng.random((n_q, n_r))
        m[np.arange(n_q), np.arange(n_q) % n_r] += rng.random(n_q) > 0.4  # often right
        mats[t] = m
    return make_lake("toy", mats, gt)


def test_summary_columns_and_rows(small_lake):
    res = run(small_lake, "-d", "toy", "--format", "csv")
    assert res.exit_code == 0, res.output
    out = rows(res.stdout)
    assert list(out[0])[: len(HEAD)] == HEAD
    assert [r["scheme"] for r in out] == list(ALL_SCHEMES)
    for r in out:
        assert int(r["n_queries"]) == 12 and int(r["n_voters"]) == 3 and int(r["top_k"]) == 10
        assert float(r["accuracy"]) == pytest.approx(int(r["n_correct"]) / 12)
        assert (r["condorcet_winner_share"] != "") == (r["scheme"] == "condorcet")
        assert float(r["accuracy_low"]) <= float(r["accuracy"]) <= float(r["accuracy_high"])


def test_summary_matches_decisions_and_is_stored(small_lake):
    res = run(small_lake, "-d", "toy", "--scheme", "borda,irv", "--top-k", "3", "--format", "csv")
    assert res.exit_code == 0, res.output
    summary = {r["scheme"]: r for r in rows(res.stdout)}
    res = run(small_lake, "-d", "toy", "--scheme", "borda,irv", "--top-k", "3", "--decisions", "--format", "csv")
    dec = rows(res.stdout)
    assert list(dec[0]) == ["query_id", "scheme", "winner_ref_id", "score", "correct"]
    assert len(dec) == 24
    for s in ("borda", "irv"):
        assert int(summary[s]["n_correct"]) == sum(r["correct"] == "true" for r in dec if r["scheme"] == s)
    with Engine(small_lake.root) as e:
        stored = e.query("SELECT scheme, n_correct, top_k, techniques FROM vote_summary ORDER BY scheme")
        assert stored["scheme"].to_list() == ["borda", "irv"]
        assert stored["top_k"].to_list() == [3, 3] and stored["techniques"][0].to_list() == ["a", "b", "c"]
        assert stored["n_correct"].to_list() == [int(summary["borda"]["n_correct"]), int(summary["irv"]["n_correct"])]
        n = e.query("SELECT count(*) AS n FROM vote_decisions WHERE scheme = 'irv'")["n"][0]
        assert n == 12


def test_significance_each_pair_once_and_references(small_lake):
    res = run(small_lake, "-d", "toy", "--scheme", "plurality,borda,condorcet", "--significance", "--format", "csv")
    assert res.exit_code == 0, res.output
    out = rows(res.stdout)
    # 3 pairs of schemes once, then each scheme against the best single technique and MPF
    assert len(out) == 3 + 3 * 2
    assert list(out[0]) == ["first", "second", "n_first_only", "n_second_only", "z", "p_value", "p_holm",
                            "significant", "z_significant"]
    pairs = [frozenset((r["first"], r["second"])) for r in out[:3]]
    assert len(set(pairs)) == 3 and all(int(r["n_first_only"]) >= int(r["n_second_only"]) for r in out[:3])
    seconds = [r["second"] for r in out[3:]]
    assert seconds[3:] == ["mpf"] * 3 and len(set(seconds[:3])) == 1 and seconds[0] in {"a", "b", "c"}
    assert "best single technique" in res.stderr
    assert [float(r["p_holm"]) for r in out] == pytest.approx(holm([float(r["p_value"]) for r in out]))
    assert [r["significant"] == "true" for r in out] == [float(r["p_holm"]) < 0.05 for r in out]


def test_all_without_enough_queries_leaves_out_fold_schemes(make_lake):
    lake = make_lake("tiny", {"a": np.eye(3), "b": np.eye(3)[::-1]}, [[0], [1], [2]])
    res = run(lake, "-d", "tiny", "--format", "csv")
    assert res.exit_code == 0, res.output
    assert [r["scheme"] for r in rows(res.stdout)] == list(THESIS_SCHEMES)
    assert "leaving out weighted_plurality" in res.stderr
    # fewer queries than folds: no MPF to compare with, the best single technique only
    res = run(lake, "-d", "tiny", "--significance", "--format", "csv")
    assert res.exit_code == 0, res.output
    seconds = {r["second"] for r in rows(res.stdout)}
    assert "mpf" not in seconds and "a" in seconds and "no MPF" in res.stderr


@pytest.mark.parametrize(("args", "message"), [
    (["--top-k", "0"], "--top-k must be at least 1, got 0"),
    (["--scheme", "approval"], "unknown voting scheme 'approval'"),
    (["-t", "a"], "voting needs at least two voters (techniques), got 1: a"),
    (["-t", "a,zz"], "unknown technique 'zz'"),
    (["-d", "nowhere"], "unknown dataset 'nowhere'"),
])
def test_bad_input_is_one_line_error(small_lake, capsys, args, message):
    from vpr_analytics.cli.main import main

    full = args if args[0] == "-d" else ["-d", "toy", *args]
    with pytest.raises(SystemExit) as exc:
        main(["--lake", str(small_lake.root), "vote", *full])
    err = capsys.readouterr().err
    assert exc.value.code == 1
    assert f"Error: {message}" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) <= 2  # at most a note plus the error line


# ---- real data ----

@pytest.mark.slow
@pytest.mark.parametrize("dataset", ["spedtest", "corridor"])
@pytest.mark.parametrize("voters", ["thesis8", "all10"])
def test_real_data_all_schemes(real_lake, dataset, voters):
    args = ["-d", dataset, "--format", "csv"] + (["-t", T8] if voters == "thesis8" else [])
    res = CliRunner().invoke(cli, ["--lake", str(real_lake.root), "vote", *args], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    out = rows(res.stdout)
    n_q = {"spedtest": 607, "corridor": 111}[dataset]
    assert [r["scheme"] for r in out] == list(ALL_SCHEMES)
    for r in out:
        assert int(r["n_queries"]) == n_q and int(r["n_voters"]) == (8 if voters == "thesis8" else 10)
        assert 0.5 < float(r["accuracy"]) <= 1 and 0 < float(r["auc_pr"]) <= 1
    share = float(next(r for r in out if r["scheme"] == "condorcet")["condorcet_winner_share"])
    assert 0 < share <= 1


@pytest.mark.slow
def test_real_corridor_matches_reference(real_lake):
    """The first 25 Corridor queries, 8 voters, K = 10, against the plain-Python oracle."""
    techniques = T8.split(",")
    with Engine(real_lake.root) as e:
        got = vote_decisions(e, "corridor", techniques, list(THESIS_SCHEMES), VoteConfig(top_k=10))
        scores = e.query("SELECT technique, query_id, ref_id, similarity FROM scores "
                         "WHERE dataset = 'corridor' AND query_id < 25 ORDER BY technique, query_id, ref_id")
    by = {(r["query_id"], r["scheme"]): r["winner_ref_id"] for r in got.to_dicts()}
    sims = {t: scores.filter(scores["technique"] == t)["similarity"].to_numpy().reshape(25, -1) for t in techniques}
    for q in range(25):
        want = ref.winners(ref.Profile([sims[t][q] for t in techniques], 10))
        assert {s: by[q, s] for s in THESIS_SCHEMES} == want, q
