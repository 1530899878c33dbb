"""Pipelines of named SQL steps (vpr_analytics/sqlpipeline.py): binding, one query per fetched step,
shared steps computed once, debug mode, temporary names dropped; and the Engine interface."""

from __future__ import annotations

import logging

import numpy as np
import polars as pl
import pytest

from vpr_analytics.engine import DuckDBEngine, Engine
from vpr_analytics.engine_spark import SparkEngine
from vpr_analytics.errors import VprError
from vpr_analytics.sqlpipeline import DEBUG_ENV, Pipeline, debug_mode


@pytest.fixture
def lake(make_lake):
    rng = np.random.default_rng(5)
    mats = {t: rng.random((6, 5)).astype(np.float32) for t in ("a", "b", "c")}
    return make_lake("d", mats, [[i % 5] for i in range(6)])


def _temporary(eng: DuckDBEngine) -> list[str]:
    return eng.query("SELECT view_name AS n FROM duckdb_views() WHERE temporary AND view_name LIKE 'vpr__%' "
                     "UNION ALL SELECT table_name FROM duckdb_tables() WHERE temporary")["n"].to_list()


def test_engine_opens_duckdb_and_both_engines_implement_the_interface(tmp_path):
    eng = Engine(tmp_path)
    assert isinstance(eng, DuckDBEngine) and isinstance(eng, Engine) and eng.dialect == "duckdb"
    eng.close()
    assert issubclass(SparkEngine, Engine) and SparkEngine.dialect == "spark"
    primitives = ["_render", "_alias", "_execute", "_create", "_put", "_columns", "_drop", "query", "refresh",
                  "close"]
    for cls in (DuckDBEngine, SparkEngine):
        missing = [m for m in primitives if getattr(cls, m) is getattr(Engine, m)]
        assert not missing, f"{cls.__name__} does not implement {missing}"


def test_steps_bind_inputs_by_name_or_as_told(lake):
    with Engine(lake.root) as eng, eng.pipeline("pairs") as p:
        p.step("pair_contingency", "complementarity/pair_contingency", dataset="d")
        p.step("pair_complementarity", "complementarity/complementarity")  # bound by name
        p.step("counts_again", "complementarity/pair_contingency", dataset="d")
        p.step("mape_of_again", "complementarity/mape", inputs={"pair_contingency": "counts_again"})
        comp, mape = p.fetch("pair_complementarity", "mape_of_again")
    assert comp.height == mape.height == 6
    assert comp.columns == ["dataset", "primary", "secondary", "complementarity"]


def test_a_step_must_bind_exactly_its_declared_inputs(lake):
    with Engine(lake.root) as eng, eng.pipeline("bad") as p:
        with pytest.raises(VprError, match="input pair_contingency of complementarity/mape is bound to no step"):
            p.step("m", "complementarity/mape")
        p.step("c", "complementarity/pair_contingency", dataset="d")
        with pytest.raises(VprError, match=r"declares no input \['nope'\]"):
            p.step("m", "complementarity/mape", inputs={"pair_contingency": "c", "nope": "c"})
        with pytest.raises(VprError, match="already named 'c'"):
            p.step("c", "complementarity/pair_contingency", dataset="d")
        with pytest.raises(VprError, match="is a lake table or derived view"):
            p.step("outcomes", "complementarity/pair_contingency", dataset="d")
        with pytest.raises(VprError, match=r"parameters missing \['dataset'\]"):
            p.step("x", "complementarity/pair_contingency")
        p.frame("thin", pl.DataFrame({"dataset": ["d"]}))
        with pytest.raises(VprError, match=r"lacks column\(s\)"):
            p.step("m", "complementarity/mape", inputs={"pair_contingency": "thin"})
        with pytest.raises(VprError, match="has no step 'zzz'"):
            p.fetch("zzz")


def test_parameters_are_kept_apart_per_step(lake):
    """Two steps of one statistic with different values of the same parameter, in one query."""
    with Engine(lake.root) as eng, eng.pipeline("cut") as p:
        p.step("technique_results", "outcomes/stored", dataset="d")
        for n in (1, 3):
            p.frame(f"cut_{n}", pl.DataFrame({"n": [n]}, schema={"n": pl.Int32}))
            p.step(f"recall_{n}", "metrics/recall_at_n", inputs={"recall_cutoffs": f"cut_{n}"})
        one, three = p.fetch("recall_1", "recall_3")
    assert one["n"].unique().to_list() == [1] and three["n"].unique().to_list() == [3]
    assert (three["n_hit"] >= one["n_hit"]).all()


def test_a_step_two_fetched_steps_read_is_computed_once(lake, caplog):
    eng = Engine(lake.root)
    with eng.pipeline("shared", debug=False) as p:
        p.step("pair_contingency", "complementarity/pair_contingency", dataset="d")
        p.step("comp", "complementarity/complementarity")
        p.step("mape", "complementarity/mape")
        with caplog.at_level(logging.DEBUG, logger="vpr_analytics.sql"):
            p.fetch("comp", "mape")
        into = [r.getMessage() for r in caplog.records if " rows into " in r.getMessage()]
        assert len(into) == 1 and "step pair_contingency" in into[0]
        ran = [r.getMessage() for r in caplog.records if " rows in " in r.getMessage()]
        assert len(ran) == 2  # one statement per fetched step
        assert len(_temporary(eng)) == 1
    assert _temporary(eng) == []  # closing the pipeline dropped its table
    eng.close()


def test_debug_mode_materialises_and_logs_every_step_with_the_same_results(lake, caplog, monkeypatch):
    def run(eng: Engine, debug: bool | None) -> list[pl.DataFrame]:
        with eng.pipeline("dbg", debug=debug) as p:
            p.step("pair_contingency", "complementarity/pair_contingency", dataset="d")
            p.step("pair_complementarity", "complementarity/complementarity")
            p.step("pair_mape", "complementarity/mape")
            p.step("pair_jaccard", "complementarity/jaccard_overlap", dataset="d")
            p.step("table", "complementarity/pair_table", techniques=["a", "b", "c"])
            return p.fetch("table", "pair_mape")

    with Engine(lake.root) as eng:
        plain = run(eng, False)
        with caplog.at_level(logging.INFO, logger="vpr_analytics.sql"):
            debugged = run(eng, True)
        steps = [r.getMessage() for r in caplog.records if "rows in" in r.getMessage() and "columns" in r.getMessage()]
        assert len(steps) == 5
        assert "step pair_mape (complementarity/mape): 6 rows" in "\n".join(steps)
        assert all("SELECT" in s for s in steps)  # each with its SQL
        monkeypatch.setenv(DEBUG_ENV, "1")
        assert debug_mode() and eng.pipeline("x").debug
        monkeypatch.setenv(DEBUG_ENV, "0")
        assert not debug_mode()
    for a, b in zip(plain, debugged, strict=True):
        assert a.equals(b)


def test_debug_mode_checks_the_columns_a_step_hands_on(lake):
    """A step bound to a relation without the columns the consumer declares fails in debug mode,
    naming both (outside debug mode the engine's own error names the missing column)."""
    with Engine(lake.root) as eng, Pipeline(eng, "cols", debug=True) as p:
        p.step("acc", "metrics/accuracy", dataset="d")
        with pytest.raises(VprError, match=r"input pair_contingency \(step acc\) lacks column"):
            p.step("m", "complementarity/mape", inputs={"pair_contingency": "acc"})


def test_cli_debug_runs_pipelines_step_by_step(lake, caplog, monkeypatch):
    from click.testing import CliRunner

    from vpr_analytics.cli.main import cli

    monkeypatch.delenv(DEBUG_ENV, raising=False)
    with caplog.at_level(logging.INFO, logger="vpr_analytics.sql"):
        result = CliRunner().invoke(cli, ["--lake", str(lake.root), "--debug", "complementarity", "--dataset", "d"])
    assert result.exit_code == 0, result.output
    assert any("step pair_contingency (complementarity/pair_contingency): 6 rows" in r.getMessage()
               for r in caplog.records)


def test_a_fresh_prefix_is_not_reused_by_a_second_round_of_named_steps(lake):
    """Instant runoff names its steps `<fresh>_standing_0`, ...: running it twice on one profile
    must not collide (the second run gets `irv_2_...`)."""
    with Engine(lake.root) as eng, eng.pipeline("fresh") as p:
        first = p.fresh("irv")
        p.frame(f"{first}_standing_0", pl.DataFrame({"n": [1]}))
        second = p.fresh("irv")
        p.frame(f"{second}_standing_0", pl.DataFrame({"n": [2]}))
        assert (first, second) == ("irv", "irv_2")
        assert p.fresh("other") == "other"
