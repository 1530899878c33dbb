"""The SQL loader and the engine: declared parameters, errors carrying the SQL."""

from __future__ import annotations

from pathlib import Path

import pytest

from vpr_analytics import sqlfiles
from vpr_analytics.engine import Engine, SqlError
from vpr_analytics.errors import VprError


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / f"{name}.sql"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def test_header_and_params(tmp_path):
    path = write(tmp_path, "fam/stat", "-- name: fam/stat\n-- description: a sum\n-- param: x  a number\nSELECT $x + 1 AS y\n")
    stat = sqlfiles.parse_sql_file(path, "fam/stat")
    assert stat.params == {"x": "a number"}
    assert stat.description == "a sum"
    assert stat.text == "SELECT $x + 1 AS y"


def test_undeclared_and_unused_params_are_refused(tmp_path):
    path = write(tmp_path, "a", "-- name: a\n-- param: x  unused\nSELECT $y\n")
    with pytest.raises(VprError, match=r"used but not declared \['y'\], declared but unused \['x'\]"):
        sqlfiles.parse_sql_file(path, "a")
    # a `$` inside a string literal or comment is not a parameter
    path = write(tmp_path, "b", "-- name: b\nSELECT '$x' AS s -- $y\n")
    assert sqlfiles.parse_sql_file(path, "b").params == {}


def test_wrong_name_is_refused(tmp_path):
    path = write(tmp_path, "a", "-- name: other\nSELECT 1\n")
    with pytest.raises(VprError, match="expected 'a'"):
        sqlfiles.parse_sql_file(path, "a")


def test_every_shipped_statistic_loads():
    names = sqlfiles.available()
    assert "outcomes/outcomes" in names
    for name in names:
        sqlfiles.load(name)


def test_engine_checks_params_and_wraps_errors(tmp_path):
    with Engine(tmp_path) as eng:
        with pytest.raises(VprError, match=r"parameters missing \['dataset'\]"):
            eng.sql("outcomes/stored")
        with pytest.raises(SqlError) as info:
            eng.query("SELECT no_such_column FROM scores")
        assert "no_such_column" in info.value.sql
        assert "\n" not in str(info.value)
        assert eng.query("SELECT $v * 2 AS w", {"v": 21})["w"][0] == 42
