"""The Spark engine's parts that need no Spark (so `make test` runs them): dialect overrides,
parameter markers, and the CLI's error when PySpark is missing. The Spark runs themselves are
in test_spark_parity.py."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from vpr_analytics import sqlfiles
from vpr_analytics.engine_spark import named_markers, to_spark
from vpr_analytics.errors import VprError


def test_every_override_says_why_and_matches_its_statistic():
    root = sqlfiles.SQL_DIR
    overrides = sorted(root.rglob("*.spark.sql"))
    assert overrides, "expected at least the voting/ballots override"
    for path in overrides:
        name = str(path.relative_to(root)).removesuffix(".spark.sql")
        assert (root / f"{name}.sql").is_file(), f"{path}: no statistic {name} to override"
        assert any(line.startswith("-- override:") for line in path.read_text().splitlines()), \
            f"{path}: no `-- override:` line saying why"
        stat = sqlfiles.load(name, dialect="spark")
        assert stat.dialect == "spark" and stat.path == path
        assert sqlfiles.load(name).path == root / f"{name}.sql"  # DuckDB keeps its own file
    assert not any(n.endswith(".spark") for n in sqlfiles.available())


def test_parameters_become_named_markers():
    assert to_spark("SELECT * FROM t WHERE a = $dataset AND b < $n") == "SELECT * FROM t WHERE a = :dataset AND b < :n"
    assert named_markers("SELECT '$x' AS s, $y -- $z\nFROM t") == "SELECT '$x' AS s, :y -- $z\nFROM t"


def test_what_sqlglot_cannot_say_in_spark_is_an_error():
    # max(x, n) (DuckDB: the n largest values) has no Spark form: an error naming the way out
    with pytest.raises(VprError, match="spark.sql override"):
        to_spark("SELECT max(similarity, 3) FROM scores")


def test_an_override_must_declare_the_same_parameters(tmp_path):
    (tmp_path / "fam").mkdir()
    (tmp_path / "fam" / "stat.sql").write_text("-- name: fam/stat\n-- param: a  doc\nSELECT $a AS x\n")
    (tmp_path / "fam" / "stat.spark.sql").write_text(
        "-- name: fam/stat\n-- override: test\n-- param: b  doc\nSELECT $b AS x\n")
    assert sqlfiles.load("fam/stat", tmp_path).text == "SELECT $a AS x"
    with pytest.raises(VprError, match="declares parameters"):
        sqlfiles.load("fam/stat", tmp_path, dialect="spark")
    assert sqlfiles.available(tmp_path) == ["fam/stat"]


def test_cli_spark_without_pyspark(make_lake, monkeypatch, capsys):
    """No PySpark: `--engine spark` is one `Error:` line telling how to install the extra."""
    from vpr_analytics import engine_spark

    lake = make_lake("ds", {"a": np.eye(3, dtype=np.float32)}, [[0], [1], [2]])
    monkeypatch.setitem(sys.modules, "pyspark", None)  # `import pyspark` now raises ImportError
    assert "pip install 'vpr-analytics[spark]'" in (engine_spark.unavailable_reason() or "")
    from vpr_analytics.cli.main import main

    with pytest.raises(SystemExit) as info:
        main(["--lake", str(lake.root), "--engine", "spark", "sql", "select 1"])
    assert info.value.code == 1
    err = capsys.readouterr().err
    assert err.startswith("Error: --engine spark: the Spark engine needs PySpark")
    assert "pip install 'vpr-analytics[spark]'" in err and "Traceback" not in err
