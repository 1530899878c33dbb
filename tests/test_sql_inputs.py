"""Every SQL file reads only what it declares, and a dialect override means what its DuckDB file means.

A statistic of sql/ may read lake tables (data_schema/), derived views (sql/views/), its own
CTEs and the inputs its header declares (`-- input: name (cols)`); a derived view reads
tables, other views and its CTEs. Relations are found by parsing each file with sqlglot
(DuckDB's dialect, Spark's for `.spark.sql` overrides), not by matching words.
"""

from __future__ import annotations

import re
from functools import cache
from pathlib import Path

import numpy as np
import polars as pl
import pytest
import sqlglot
from conftest import build_lake
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from sqlglot import exp

from vpr_analytics import sqlfiles
from vpr_analytics.engine import Engine, declared_input_names
from vpr_analytics.errors import VprError
from vpr_analytics.paths import SQL_DIR
from vpr_analytics.schema import all_schemas
from vpr_analytics.views import derived_views

VIEWS = "views"
_PARAM = re.compile(r"\$([A-Za-z_][A-Za-z0-9_]*)")


def sql_files() -> list[Path]:
    return sorted(p for p in SQL_DIR.rglob("*.sql"))


def _name(path: Path) -> str:
    rel = path.relative_to(SQL_DIR)
    return str(rel.with_name(rel.name.split(".")[0]))


def _dialect(path: Path) -> str:
    parts = path.name.split(".")
    return parts[1] if len(parts) == 3 else "duckdb"


@cache
def _tree(path: Path) -> exp.Expression:
    stat = sqlfiles.parse_sql_file(path, _name(path))
    text = stat.text
    if _dialect(path) == "spark":  # Spark's parameter markers are :name
        text = _PARAM.sub(lambda m: f":{m.group(1)}", text)
    return sqlglot.parse_one(text, read=_dialect(path))


def relations(tree: exp.Expression) -> set[str]:
    """The names of the relations a statement reads (FROM / JOIN), table functions left out."""
    return {t.name for t in tree.find_all(exp.Table) if isinstance(t.this, exp.Identifier)}


def ctes(tree: exp.Expression) -> set[str]:
    return {c.alias for c in tree.find_all(exp.CTE)}


LAKE = frozenset(all_schemas())
DERIVED = frozenset(n for n, _ in derived_views())


@pytest.mark.parametrize("path", sql_files(), ids=lambda p: str(p.relative_to(SQL_DIR)))
def test_every_relation_is_declared(path):
    name = _name(path)
    stat = sqlfiles.parse_sql_file(path, name)
    tree = _tree(path)
    own = ctes(tree)
    if name.startswith(f"{VIEWS}/"):
        allowed = LAKE | DERIVED | own | {"parts"}
        assert not stat.inputs, f"{path}: a derived view declares no inputs"
    else:
        allowed = LAKE | DERIVED | own | set(stat.inputs)
    undeclared = sorted(relations(tree) - allowed)
    assert not undeclared, (f"{path} reads {undeclared}: neither a lake table, a derived view, a CTE of the "
                            f"file nor a declared input (`-- input: name (columns)`)")
    # a declared input is read as a relation (not only named in a comment or a column)
    unread = sorted(set(stat.inputs) - relations(tree))
    assert not unread, f"{path} declares input(s) {unread} it never reads"
    # nothing the file defines hides what it is given: CTEs never shadow an input or a lake table
    shadowing = sorted(own & (set(stat.inputs) | LAKE | DERIVED))
    assert not shadowing, f"{path}: CTE(s) {shadowing} shadow an input, a lake table or a derived view"


def test_inputs_are_not_lake_names_and_most_statistics_declare_theirs():
    declared = declared_input_names()
    assert not declared & (LAKE | DERIVED)
    with_inputs = [n for n in sqlfiles.available() if sqlfiles.load(n).inputs]
    assert len(with_inputs) >= 30  # every statistic that reads a computed relation declares it


def test_a_statistic_reading_an_undeclared_relation_is_caught(tmp_path):
    """The walk above on a file that reads a relation it does not declare."""
    path = tmp_path / "fam" / "stat.sql"
    path.parent.mkdir()
    path.write_text("-- name: fam/stat\n-- input: given (a)\nSELECT g.a FROM given AS g JOIN hidden AS h ON h.a = g.a\n")
    tree = sqlglot.parse_one(sqlfiles.parse_sql_file(path, "fam/stat").text, read="duckdb")
    assert relations(tree) - (LAKE | DERIVED | ctes(tree) | {"given"}) == {"hidden"}


def test_the_loader_parses_inputs_and_refuses_bad_ones(tmp_path):
    def load(text: str) -> sqlfiles.SqlFile:
        path = tmp_path / "s.sql"
        path.write_text("-- name: s\n" + text)
        return sqlfiles.parse_sql_file(path, "s")

    stat = load("-- input: things (a, b)  what they are\nSELECT a, b FROM things\n")
    assert stat.inputs == {"things": ("a", "b")}
    with pytest.raises(VprError, match="must list the columns"):
        load("-- input: things ()\nSELECT 1 FROM things\n")
    with pytest.raises(VprError, match=r"name \(col, \.\.\.\)"):
        load("-- input: things\nSELECT 1 FROM things\n")
    with pytest.raises(VprError, match="declared twice"):
        load("-- input: t (a)\n-- input: t (a)\nSELECT a FROM t\n")
    with pytest.raises(VprError, match="never reads"):
        load("-- input: unused (a)\nSELECT 1\n")
    with pytest.raises(VprError, match="cannot be a parameter name"):
        load("-- param: inputs  no\nSELECT $inputs\n")


def test_engine_sql_needs_exactly_the_declared_inputs(tmp_path):
    frame = pl.DataFrame({"value": [1.0]})
    with Engine(tmp_path) as eng:
        with pytest.raises(VprError, match=r"inputs missing \['sweep_values'\]"):
            eng.sql("metrics/protocol_sweep", dataset="d", protocol="tolerance")
        with pytest.raises(VprError, match=r"not declared \['extra'\]"):
            eng.sql("metrics/protocol_sweep", inputs={"sweep_values": frame, "extra": frame}, dataset="d",
                    protocol="tolerance")
        with pytest.raises(VprError, match=r"lacks column\(s\) \['value'\]"):
            eng.sql("metrics/protocol_sweep", inputs={"sweep_values": pl.DataFrame({"v": [1.0]})}, dataset="d",
                    protocol="tolerance")
        # a frame registered for ad hoc SQL can never stand in for an input: those names are refused
        with pytest.raises(VprError, match="declare it as an input"):
            eng.register("sweep_values", frame)
        with pytest.raises(VprError, match="derived view or lake table"):
            eng.register("outcomes", frame)
        eng.register("my_frame", frame)
        assert eng.query("SELECT sum(value) AS s FROM my_frame")["s"][0] == 1.0
        # the input is bound for that one statement only: nothing is left registered
        eng.sql("metrics/protocol_sweep", inputs={"sweep_values": frame}, dataset="d", protocol="tolerance")
        left = eng.query("SELECT view_name FROM duckdb_views() WHERE temporary AND (view_name LIKE 'vpr%' "
                         "OR view_name = 'my_frame') UNION ALL SELECT table_name FROM duckdb_tables() "
                         "WHERE temporary")["view_name"].to_list()
        assert left == ["my_frame"]


# --- a dialect override and its DuckDB file mean the same ----------------------------------------------

OVERRIDES = sorted(p for p in sql_files() if _dialect(p) == "spark")


def as_duckdb(path: Path, where: Path) -> sqlfiles.SqlFile:
    """The override, transpiled back to DuckDB (parameters as $name), as a statistic of its own."""
    stat = sqlfiles.parse_sql_file(path, _name(path))
    header = [f"-- name: {stat.name}", *(f"-- param: {p}" for p in stat.params),
              *(f"-- input: {i} ({', '.join(c)})" for i, c in stat.inputs.items())]
    body = sqlglot.transpile(_tree(path).sql(dialect="spark"), read="spark", write="duckdb")[0]
    target = where / path.name
    target.write_text("\n".join(header) + "\n" + body + "\n")
    return sqlfiles.parse_sql_file(target, stat.name)


def test_every_override_is_listed_here():
    assert {_name(p) for p in OVERRIDES} == {"metrics/list_tops", "voting/ballot_cut"}


@st.composite
def tied_lakes(draw):
    """2-3 techniques, coarse similarities (ties everywhere), GT lists with empty ones."""
    q, r = draw(st.integers(1, 6)), draw(st.integers(1, 7))
    grid = draw(st.sampled_from([2, 4, 1000]))
    seed = draw(st.integers(0, 10_000))
    rng = np.random.default_rng(seed)
    mats = {t: (rng.integers(0, grid, size=(q, r)) / grid).astype(np.float32)
            for t in ("a", "b", "c")[:draw(st.integers(2, 3))]}
    gt = [sorted(rng.choice(r, size=int(rng.integers(0, min(r, 3) + 1)), replace=False).tolist()) for _ in range(q)]
    return mats, gt, draw(st.integers(1, 4))


HYP = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@HYP
@given(tied_lakes())
def test_overrides_match_their_duckdb_files(tmp_path_factory, case):
    mats, gt, top_k = case
    lake = build_lake(tmp_path_factory.mktemp("ovr") / "lake", "d", mats, gt)
    voters = pl.DataFrame({"voter": list(range(1, len(mats) + 1)), "technique": list(mats)},
                          schema={"voter": pl.Int32, "technique": pl.String})
    where = tmp_path_factory.mktemp("ovr-sql")
    with Engine(lake.root) as eng:
        for path in OVERRIDES:
            name = _name(path)
            stat = sqlfiles.load(name)
            params = {k: v for k, v in {"dataset": "d", "top_k": top_k}.items() if k in stat.params}
            got = {}
            for which, statistic in (("duckdb", name), ("override", as_duckdb(path, where))):
                with eng.pipeline("override") as p:
                    if "vote_voters" in stat.inputs:
                        p.frame("vote_voters", voters)
                    if "gt_scores" in stat.inputs:
                        p.step("gt_scores", "metrics/gt_scores", dataset="d")
                    got[which] = p.fetch_one(p.step("result", statistic, **params))
            want, mine = got["duckdb"], got["override"]
            assert mine.columns == want.columns, name
            keys = [c for c, t in want.schema.items() if not t.is_float()]
            assert mine.sort(keys, nulls_last=True).equals(want.sort(keys, nulls_last=True).cast(dict(mine.schema))), name
