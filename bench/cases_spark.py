"""DuckDB vs Spark local (issue 10): the same analytics, the same lake, both engines.

ours_s is the DuckDB engine, baseline "spark_local" the SparkEngine on `local[2]` (one JVM
started once, outside the timings; each timed run opens a fresh engine, as a `vpr` command
does, so both sides pay their view set-up). Results are checked equal before timing.
"""

from __future__ import annotations

from typing import Any

import polars as pl

from vpr_analytics.analytics.complementarity import pair_table
from vpr_analytics.analytics.voting import VoteConfig, vote_decisions
from vpr_analytics.engine import Engine

from .data import spedtest_lake
from .harness import Row, compare, shape

VOTERS = ["alexnet_vpr", "amosnet", "calc", "cohog", "hog", "hybridnet", "netvlad", "regionvlad"]


def _same(a: object, b: object) -> None:
    assert isinstance(a, pl.DataFrame) and isinstance(b, pl.DataFrame)
    assert a.columns == b.columns and a.height == b.height, "DuckDB and Spark disagree on the shape"
    for col in a.columns:
        x, y = a[col], b[col]
        if x.dtype.is_float():
            assert ((x - y).abs() <= 1e-9 * x.abs().clip(lower_bound=1.0)).fill_null(True).all() or x.equals(y), col
        else:
            assert x.equals(y), f"DuckDB and Spark disagree on {col}"


def bench_spark() -> list[Row]:
    """All-pairs complementarity and Borda voting on SPEDTEST: DuckDB vs Spark local."""
    lake = spedtest_lake()
    if lake is None:
        return []
    from vpr_analytics.engine_spark import SparkEngine, start_session, unavailable_reason

    if unavailable_reason():
        return []
    spark = start_session("local[2]")
    try:
        def on_duckdb(fn: Any) -> Any:
            def run() -> object:
                with Engine(lake.root) as engine:
                    return fn(engine)
            return run

        def on_spark(fn: Any) -> Any:
            def run() -> object:
                with SparkEngine(lake.root, spark=spark) as engine:
                    return fn(engine)
            return run

        def pairs(engine: Any) -> pl.DataFrame:
            return pair_table(engine, "spedtest")

        def borda(engine: Any) -> pl.DataFrame:
            return vote_decisions(engine, "spedtest", VOTERS, ["borda"], VoteConfig(top_k=10))

        with Engine(lake.root) as engine:
            q, r = engine.query("SELECT n_queries, n_refs FROM datasets WHERE dataset = 'spedtest'").row(0)
            n_tech = engine.query("SELECT count(*) AS n FROM techniques WHERE dataset = 'spedtest'")["n"][0]
        data = shape("spedtest", q, r, n_tech)
        none = {"spark_local": None}  # no target: Spark local is the small-data price of scaling out
        rows = compare("complementarity all pairs", data, on_duckdb(pairs), {"spark_local": on_spark(pairs)},
                       check=_same, extra={"pairs": n_tech * (n_tech - 1), "spark_master": "local[2]"}, targets=none)
        rows += compare("vote borda", data, on_duckdb(borda), {"spark_local": on_spark(borda)},
                        check=_same, extra={"voters": len(VOTERS), "top_k": 10, "spark_master": "local[2]"},
                        targets=none)
        return rows
    finally:
        spark.stop()
