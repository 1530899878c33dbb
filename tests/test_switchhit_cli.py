"""`vpr switchhit`: output columns and rows, the lake result table, comparisons, errors."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest
from click.testing import CliRunner

from vpr_analytics.cli.main import cli, main
from vpr_analytics.engine import Engine


@pytest.fixture
def toy_lake(make_lake):
    rng = np.random.default_rng(11)
    q = 16
    mats = {}
    for t in ("a", "b", "c", "d"):
        m = rng.random((q, q))
        hit = rng.random(q) < 0.6
        m[np.arange(q)[hit], np.arange(q)[hit]] += 0.5  # right matches get higher scores
        mats[t] = m
    return make_lake("toy", mats, [[i] for i in range(q)])


def run(lake, *args):
    return CliRunner().invoke(cli, ["--lake", str(lake.root), *args])


def table(res):
    return list(csv.reader(io.StringIO(res.stdout.strip())))


def test_summary_rows_and_columns(toy_lake):
    res = run(toy_lake, "switchhit", "-d", "toy", "-t", "b,a,c", "--folds", "4", "--format", "csv")
    assert res.exit_code == 0, res.output
    head, *body = table(res)
    assert head == ["system", "n_correct", "accuracy", "share_chosen"]
    assert [r[0] for r in body] == ["b", "a", "c", "switchhit"]
    shares = [float(r[3]) for r in body]
    assert sum(shares[:3]) == pytest.approx(1.0) and shares[3] == 1.0
    assert all(float(r[2]) == pytest.approx(int(r[1]) / 16) for r in body)
    assert "SwitchHit" in res.stderr and "best member" in res.stderr


def test_decisions_and_result_table(toy_lake):
    res = run(toy_lake, "switchhit", "-d", "toy", "-t", "a,b,c", "--decisions", "--format", "csv",
              "--likelihood", "thesis", "--threshold", "0.6")
    assert res.exit_code == 0, res.output
    head, *body = table(res)
    assert head == ["query_id", "fold", "path", "n_switches", "chosen", "top1_ref_id", "posterior", "correct",
                    "techniques_run"]
    assert len(body) == 16 and all(r[2].split(";")[0] == "a" for r in body)
    with Engine(toy_lake.root) as eng:
        stored = eng.query("SELECT * FROM switchhit_decisions WHERE dataset = 'toy'")
        runs = eng.query("SELECT * FROM switchhit_runs")
    assert stored.height == 16 and stored["combination"].unique().to_list() == ["a+b+c"]
    assert json.loads(runs["config"][0])["likelihood"] == "thesis"
    assert sorted(stored["correct"].to_list()) == sorted(r[7] == "true" for r in body)
    # --no-save leaves the lake as it was
    res = run(toy_lake, "switchhit", "-d", "toy", "-t", "b,a", "--no-save")
    with Engine(toy_lake.root) as eng:
        assert eng.query("SELECT DISTINCT run FROM switchhit_decisions").height == 1


def test_compare(toy_lake):
    res = run(toy_lake, "switchhit", "-d", "toy", "-t", "a,b,c", "--compare", "--format", "csv")
    assert res.exit_code == 0, res.output
    head, *body = table(res)
    assert head == ["system", "n_correct", "accuracy", "accuracy_low", "accuracy_high", "auc_pr", "ep", "n_first_only",
                    "n_second_only", "z", "p_value", "p_holm", "significant", "z_significant"]
    assert [r[0] for r in body] == ["a", "b", "c", "switchhit"]
    sh = int(body[3][1])
    best = max(body[:3], key=lambda r: int(r[1]))
    gain = sh - int(best[1])
    word = "beat its best member" if gain > 0 else "did not beat its best member"
    assert f"SwitchHit {word} {best[0]}" in res.stderr
    for r in body[:3]:  # McNemar counts: switchhit right & member wrong minus the reverse = gain
        assert int(r[7]) - int(r[8]) == sh - int(r[1])
        assert float(r[3]) <= float(r[2]) <= float(r[4])  # the Wilson interval holds the accuracy
    # the verdict says "significant" exactly when p_holm over the members is below 0.05
    best_row = body[[r[0] for r in body].index(best[0])]
    assert ("the difference is significant" in res.stderr) == (float(best_row[11]) < 0.05)


def test_all_combinations(toy_lake):
    res = run(toy_lake, "switchhit", "-d", "toy", "--all-combinations", "3", "--format", "csv")
    assert res.exit_code == 0, res.output
    head, *body = table(res)
    assert head[:3] == ["rank", "techniques", "primary"] and "gain_queries" in head and "z" in head
    assert len(body) == 4 * 3  # C(4, 3) combinations x 3 primaries
    gains = [int(r[head.index("gain_queries")]) for r in body]
    assert gains == sorted(gains, reverse=True)
    with Engine(toy_lake.root) as eng:
        assert eng.query("SELECT count(*) AS n FROM switchhit_decisions")["n"][0] == 12 * 16


ERRORS = [
    (["-t", "a"], "at least 2 techniques"),
    (["-t", "a,zz"], "unknown technique 'zz'"),
    (["-t", "a,b", "--folds", "17"], "more than the 16 queries"),
    (["-t", "a,b", "--threshold", "1.5"], "--threshold must be in [0, 1]"),
    (["-t", "a,b", "--threshold", "-0.5"], "--threshold must be in [0, 1]"),
    (["-t", "a,b", "--bins", "0"], "--bins must be"),
    (["-t", "a,b", "--alpha", "-1"], "--alpha must be"),
    (["-t", "a,a"], "more than once"),
    (["--all-combinations", "5"], "needs at least 5 techniques"),
    ([], "give --techniques"),
]


@pytest.mark.parametrize(("args", "message"), ERRORS)
def test_errors_are_one_line(toy_lake, capsys, args, message):
    with pytest.raises(SystemExit) as exit_info:
        main(["--lake", str(toy_lake.root), "switchhit", "-d", "toy", *args])
    assert exit_info.value.code == 1
    err = capsys.readouterr().err
    assert err.startswith("Error: ") and message in err and "Traceback" not in err


def test_pr_curve(toy_lake):
    res = run(toy_lake, "switchhit", "-d", "toy", "-t", "a,b", "--pr-curve", "--no-save", "--format", "csv")
    assert res.exit_code == 0, res.output
    head, *body = table(res)
    assert head == ["system", "threshold", "precision", "recall"]
    assert {r[0] for r in body} == {"a", "b", "switchhit"}
    # the final point of every curve is recall 0, precision 1 (sklearn's convention)
    last = {r[0]: r for r in body}
    assert all(float(r[2]) == 1.0 and float(r[3]) == 0.0 for r in last.values())
