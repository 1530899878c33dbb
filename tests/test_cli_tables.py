"""Readable tables: 4 significant digits, fitted to the terminal, --wide and --columns; CSV and
JSON keep every column at full precision."""

from __future__ import annotations

import json
import math

import polars as pl
import pytest
from click.testing import CliRunner
from test_complementarity import one_hot

from vpr_analytics.cli.main import cli
from vpr_analytics.cli.tables import format_value, render
from vpr_analytics.display import format_float


def test_four_significant_digits():
    assert format_float(0.85667215815486) == "0.8567"
    assert format_float(12.164912) == "12.16"
    assert format_float(4.11597033439493e-06) == "4.116e-06"
    assert format_float(607.0) == "607"
    assert format_float(0.0) == "0" and format_float(math.nan) == "NaN" and format_float(-math.inf) == "-inf"
    assert format_value(None) == "null" and format_value(True) == "true" and format_value(["a", "b"]) == "a;b"
    assert format_value("x" * 50) == "x" * 39 + "…"


def test_render_aligns_merges_intervals_and_fits():
    frame = pl.DataFrame({"system": ["plurality", "amosnet"], "accuracy": [0.85667215815486, 0.794069],
                          "accuracy_low": [0.82655, 0.76011], "accuracy_high": [0.88231, 0.82434],
                          "n_correct": [520, 482]})
    out = render(frame, width=200)
    lines = out.text.splitlines()
    assert lines[0].split() == ["system", "accuracy", "accuracy_95ci", "n_correct"]
    assert "[0.8266, 0.8823]" in lines[2] and lines[2].rstrip().endswith("520")
    assert lines[2].index("0.8567") + len("0.8567") == lines[3].index("0.7941") + len("0.7941")  # right-aligned
    assert out.hidden == []
    narrow = render(frame, width=30)
    assert narrow.hidden and all(len(line) <= 30 for line in narrow.text.splitlines())
    assert narrow.text.splitlines()[0].startswith("system")  # the first column always stays
    wide = render(frame, width=30, fit=False)
    assert wide.hidden == [] and "n_correct" in wide.text


def test_long_text_is_shortened_before_columns_go():
    # 31 + 6 + 11 characters and two gaps of 2: 52 > 40, so the text column loses 12: 19 wide
    frame = pl.DataFrame({"system": ["switchhit:netvlad+amosnet+cohog"], "p_holm": [0.5], "significant": [False]})
    out = render(frame, width=40)
    assert out.hidden == [] and out.text.splitlines()[2].startswith("switchhit:netvlad+…  ")
    assert all(len(line) <= 40 for line in out.text.splitlines())


@pytest.fixture
def toy(make_lake):
    gt = [[0], [1], [2], [3]]
    return make_lake("toy", {"a": one_hot([0, 1, 2, 0], 4), "b": one_hot([1, 1, 2, 3], 4),
                             "c": one_hot([1, 0, 0, 0], 4)}, gt)


def invoke(toy, *args, env=None):
    return CliRunner().invoke(cli, ["--lake", str(toy.root), *args], env=env)


def test_table_fits_the_terminal_and_says_what_it_leaves_out(toy):
    res = invoke(toy, "mcnemar", "-d", "toy", "--no-save", env={"COLUMNS": "60"})
    assert res.exit_code == 0, res.output
    assert all(len(line) <= 60 for line in res.stdout.splitlines()[1:])
    assert "not shown:" in res.stderr and "--wide" in res.stderr
    wide = invoke(toy, "mcnemar", "-d", "toy", "--no-save", "--wide", env={"COLUMNS": "60"})
    assert "z_significant" in wide.stdout and "not shown" not in wide.stderr
    # 1.732 (4 significant digits of 3 / sqrt(3)) in the table, full precision in CSV and JSON
    assert "1.732 " in wide.stdout and "1.73205" not in wide.stdout
    csv = invoke(toy, "mcnemar", "-d", "toy", "--no-save", "--format", "csv")
    assert "1.7320508075688" in csv.stdout
    rows = json.loads(invoke(toy, "mcnemar", "-d", "toy", "--no-save", "--format", "json").stdout)
    assert rows[1]["z"] == pytest.approx(math.sqrt(3)) and len(rows[1]) == 9


def test_columns_chooser_in_every_format(toy):
    res = invoke(toy, "mcnemar", "-d", "toy", "--no-save", "--columns", "second,first,p_holm", "--format", "csv")
    assert res.exit_code == 0 and res.stdout.splitlines()[0] == "second,first,p_holm"
    table = invoke(toy, "mcnemar", "-d", "toy", "--no-save", "--columns", "first,z")
    assert table.stdout.splitlines()[1].split() == ["first", "z"]
    bad = invoke(toy, "mcnemar", "-d", "toy", "--no-save", "--columns", "first,nope")
    assert bad.exit_code == 1 and "--columns: no column 'nope'" in str(bad.exception)


def test_default_columns_of_wide_commands(toy):
    res = invoke(toy, "switchhit", "-d", "toy", "--all-combinations", "2", "--no-save", "--folds", "2",
                 env={"COLUMNS": "100"})
    assert res.exit_code == 0, res.output
    header = res.stdout.splitlines()[1].split()
    assert header == ["rank", "techniques", "n_correct", "gain_queries", "z", "p_holm", "significant"]
    assert all(len(line) <= 100 for line in res.stdout.splitlines())
    full = invoke(toy, "switchhit", "-d", "toy", "--all-combinations", "2", "--no-save", "--folds", "2",
                  "--format", "csv")
    assert "mean_techniques_run" in full.stdout.splitlines()[0]
