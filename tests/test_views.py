"""Derived views of sql/views/: a union view is one file per part (adding a family is adding a
file), views come after the views they read, and bad declarations are refused."""

from __future__ import annotations

from pathlib import Path

import duckdb
import pytest

from vpr_analytics import sqlfiles
from vpr_analytics.errors import VprError
from vpr_analytics.views import derived_views, view_names


def write(root: Path, name: str, text: str) -> None:
    path = root / "views" / f"{name}.sql"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


UNION = """-- name: views/things
-- description: every thing
-- parts: kind, n
SELECT CAST(kind AS VARCHAR) AS kind, CAST(n AS INTEGER) AS n FROM parts
"""


def test_a_union_of_parts_and_dependencies_first(tmp_path):
    write(tmp_path, "things", UNION)
    write(tmp_path, "things/one", "-- name: views/things/one\n-- description: ones\nSELECT 1 AS n, 'one' AS kind\n")
    write(tmp_path, "big", "-- name: views/big\n-- description: reads things\nSELECT * FROM things WHERE n > 1\n")
    views = dict(derived_views(tmp_path))
    assert list(dict(derived_views(tmp_path))) == ["things", "big"]  # big reads things: after it
    con = duckdb.connect()
    for name, text in derived_views(tmp_path):
        con.execute(f"CREATE VIEW {name} AS {text}")
    assert con.sql("SELECT kind, n FROM things").fetchall() == [("one", 1)]
    # a new source of rows is one new file; its columns are taken by name
    write(tmp_path, "things/two", "-- name: views/things/two\n-- description: twos\nSELECT 'two' AS kind, 2 AS n\n")
    derived_views.cache_clear()
    con = duckdb.connect()
    for name, text in derived_views(tmp_path):
        con.execute(f"CREATE VIEW {name} AS {text}")
    assert sorted(con.sql("SELECT kind, n FROM things").fetchall()) == [("one", 1), ("two", 2)]
    assert con.sql("SELECT kind FROM big").fetchall() == [("two",)]
    assert "UNION ALL" not in views["things"]  # one part before: nothing to join


@pytest.mark.parametrize(("files", "message"), [
    ({"a": "-- name: views/a\nSELECT * FROM b\n", "b": "-- name: views/b\nSELECT * FROM a\n"}, "cycle"),
    ({"outcomes": "-- name: views/outcomes\nSELECT 1 AS x\n"}, "name of a table"),
    ({"p": "-- name: views/p\n-- param: x  a value\nSELECT $x AS x\n"}, "takes no parameters"),
    ({"u": "-- name: views/u\n-- parts: x\nSELECT x FROM parts\n"}, "holds no .sql file"),
    ({"w": "-- name: views/other\nSELECT 1 AS x\n"}, "expected 'views/w'"),
])
def test_bad_declarations_are_refused(tmp_path, files, message):
    for name, text in files.items():
        write(tmp_path, name, text)
    derived_views.cache_clear()
    with pytest.raises(VprError, match=message):
        derived_views(tmp_path)


def test_the_shipped_views():
    derived_views.cache_clear()
    names = [name for name, _ in derived_views()]
    assert names.index("system_outcomes") < names.index("system_runs") < names.index("system_outcomes_latest")
    assert {"vote_decisions_latest", "vote_summary_latest", "switchhit_decisions_latest",
            "fuse_decisions_latest"} <= set(names)
    assert "system_outcomes" in view_names() and "outcomes" in view_names()
    assert not any(n.startswith("views/") for n in sqlfiles.available())  # views are not statistics
