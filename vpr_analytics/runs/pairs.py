"""Pairs and subsets of techniques, stored: `vpr complementarity` (and `bounds`), `vpr oracle`, `vpr mcnemar`."""

from __future__ import annotations

from dataclasses import dataclass

import polars as pl

from ..analytics import complementarity, oracle
from ..analytics.significance import mcnemar_pairs, technique_outcomes
from ..engine import Engine
from ..lake import Lake
from ..results import write_results
from ..settings import OracleSettings


def run_complementarity(engine: Engine, lake: Lake, dataset: str, techniques: list[str] | None = None, *,
                        save: bool = True, wait: bool = True) -> pl.DataFrame:
    """The docs/methods.md §2 pair table (RESULT_COLUMNS) of `techniques` (default all); with
    `save`, the dataset's complementarity_pairs partition, always of every technique."""
    table = complementarity.pair_table(engine, dataset, techniques)
    if save:
        full = table if techniques is None else complementarity.pair_table(engine, dataset)
        write_results(lake, [("complementarity_pairs", full, {"dataset": dataset})], wait=wait)
    return table


def dataset_set(datasets: list[str]) -> str:
    """The partition name of a set of datasets: their ids sorted, '+'-joined."""
    return "+".join(sorted(set(datasets)))


def run_bounds(engine: Engine, lake: Lake, datasets: list[str], techniques: list[str] | None = None, *,
               save: bool = True, wait: bool = True) -> complementarity.Bounds:
    """Lower / median / upper C_BA over `datasets` (docs/methods.md §2); with `save`, the bounds
    of every technique under each dataset of the set (complementarity_bounds, partition
    (dataset, dataset_set)): a set's bounds count only while each of its datasets holds them."""
    result = complementarity.bounds(engine, datasets, techniques)
    if save:
        full = result if techniques is None else complementarity.bounds(engine, datasets)
        name = dataset_set(datasets)
        rows = full.table.with_columns(pl.lit(name).alias("dataset_set"),
                                       pl.lit(sorted(set(datasets)), pl.List(pl.String)).alias("datasets"))
        write_results(lake, [("complementarity_bounds", rows.with_columns(pl.lit(ds).alias("dataset")),
                              {"dataset": ds, "dataset_set": name}) for ds in sorted(set(datasets))], wait=wait)
    return result


@dataclass
class OracleRun:
    table: pl.DataFrame  # oracle.COLUMNS
    candidates: list[str]
    greedy_note: str | None  # set when `auto` fell back to greedy


def run_oracle(engine: Engine, lake: Lake, dataset: str, size: int, techniques: list[str],
               settings: OracleSettings = OracleSettings(), *, save: bool = True, wait: bool = True) -> OracleRun:
    """The best subsets of `size` of `techniques` by oracle accuracy; with `save`, the
    oracle_subsets partition (dataset, size) with the candidates."""
    settings.validate()
    table = oracle.oracle_subsets(engine, dataset, size, top=settings.top, techniques=techniques,
                                  method=settings.method)
    why = None
    if settings.method == "auto" and table["method"][0] == "greedy":
        why = (f"C({len(techniques)}, {size}) subsets is more than {oracle.MAX_EXHAUSTIVE}: greedy selection, "
               "may miss the best")
    if save:
        stored = table.with_columns(pl.lit(dataset).alias("dataset"),
                                    pl.lit(techniques, dtype=pl.List(pl.String)).alias("candidates"))
        write_results(lake, [("oracle_subsets", stored, {"dataset": dataset, "size": str(size)})], wait=wait)
    return OracleRun(table, techniques, why)


def run_mcnemar(engine: Engine, lake: Lake, dataset: str, techniques: list[str], every: list[str], *,
                save: bool = True, wait: bool = True) -> pl.DataFrame:
    """McNemar (docs/methods.md §7) for every pair of `techniques` once; with `save`, the
    dataset's mcnemar_pairs partition, always of `every` technique of the dataset."""
    outcomes = technique_outcomes(engine, dataset)
    table = mcnemar_pairs(engine, outcomes, techniques)
    if save:
        full = table if techniques == every else mcnemar_pairs(engine, outcomes, every)
        write_results(lake, [("mcnemar_pairs", full.with_columns(pl.lit(dataset).alias("dataset")),
                              {"dataset": dataset})], wait=wait)
    return table
