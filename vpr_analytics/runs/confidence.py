"""`vpr confidence` and `vpr select` (docs/methods.md §12): compute, then store the results."""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import UTC, datetime

import polars as pl

from ..analytics.confidence import Confidence, confidence_table
from ..analytics.selection import (
    combination_lists,
    decide,
    probabilities,
    ranking,
    summary,
    system_name,
)
from ..analytics.switchhit_report import run_id
from ..engine import Engine
from ..lake import Lake
from ..results import Result, write_results
from ..settings import ConfidenceSettings, SelectSettings


def run_confidence(engine: Engine, lake: Lake, dataset: str, techniques: list[str],
                   settings: ConfidenceSettings = ConfidenceSettings(), *, save: bool = True,
                   wait: bool = True) -> Confidence:
    """The confidence table of `techniques`; with `save`, confidence_quality and
    confidence_reliability replace the (dataset, calibration) partition in one transaction."""
    result = confidence_table(engine, dataset, techniques, settings)
    if save:
        keys = {"dataset": dataset, "calibration": settings.calibration}
        config = json.dumps(settings.as_dict(), sort_keys=True)
        write_results(lake, [
            ("confidence_quality", result.table.with_columns(pl.lit(dataset).alias("dataset"),
                                                             pl.lit(config).alias("config")), keys),
            ("confidence_reliability", result.reliability.with_columns(pl.lit(dataset).alias("dataset")), keys),
        ], wait=wait)
    return result


@dataclass
class SelectionRun:
    dataset: str
    run: str | None  # the stored run's id (None: not saved)
    techniques: list[str]
    decisions: pl.DataFrame  # DECISION_COLUMNS of analytics.selection
    summary: pl.DataFrame  # SUMMARY_COLUMNS: the selection, each member, the oracle


def _meta(dataset: str, run: str, techniques: list[str], settings: SelectSettings) -> pl.DataFrame:
    return pl.DataFrame({"dataset": [dataset], "run": [run], "mode": [settings.mode], "techniques": [techniques],
                         "config": [json.dumps(settings.as_dict(), sort_keys=True)],
                         "created_at": [datetime.now(UTC)]})


def _decision_rows(dataset: str, run: str, mode: str, combination: str, decisions: pl.DataFrame) -> pl.DataFrame:
    return decisions.with_columns(pl.lit(dataset).alias("dataset"), pl.lit(run).alias("run"),
                                  pl.lit(mode).alias("mode"), pl.lit(combination).alias("combination")).select(
        "dataset", "run", "mode", "combination", "query_id", "fold", "estimator", "chosen", "top1_ref_id", "p",
        "correct", "techniques_run")


def run_select(engine: Engine, lake: Lake, dataset: str, techniques: list[str],
               settings: SelectSettings = SelectSettings(), *, save: bool = True, wait: bool = True) -> SelectionRun:
    """Calibrated selection over the ordered `techniques`; with `save`, its decisions, settings and
    summary (selection_decisions, selection_runs, selection_summary) in one transaction."""
    prob = probabilities(engine, dataset, techniques, settings)
    decisions = decide(prob, techniques, settings)
    table = summary(engine, prob, techniques, decisions, settings.mode)
    run = None
    if save:
        run = run_id(techniques, settings, f"{system_name(settings.mode)}-{'+'.join(techniques)}")
        keys = {"dataset": dataset, "run": run}
        rows: list[Result] = [
            ("selection_decisions", _decision_rows(dataset, run, settings.mode, "+".join(techniques), decisions), keys),
            ("selection_runs", _meta(dataset, run, techniques, settings), keys),
            ("selection_summary", table.with_row_index("position").with_columns(
                pl.col("position").cast(pl.Int32), pl.lit(dataset).alias("dataset"), pl.lit(run).alias("run")), keys),
        ]
        write_results(lake, rows, wait=wait)
    return SelectionRun(dataset, run, techniques, decisions, table)


def run_select_combinations(engine: Engine, lake: Lake, dataset: str, techniques: list[str], size: int,
                            settings: SelectSettings = SelectSettings(), *, save: bool = True,
                            wait: bool = True) -> pl.DataFrame:
    """Every `size`-subset of `techniques` (input order), ranked by gain over its best member; with
    `save`, every subset's decisions as one stored run (prefix select_<mode>-all<size>)."""
    lists = combination_lists(techniques, size)
    prob = probabilities(engine, dataset, techniques, settings)
    decided = [decide(prob, members, settings) for members in lists]
    table = ranking(engine, prob, lists, decided, settings.mode)
    if save:
        run = run_id(techniques, settings, f"{system_name(settings.mode)}-all{size}")
        keys = {"dataset": dataset, "run": run}
        rows = pl.concat([_decision_rows(dataset, run, settings.mode, "+".join(m), d) for m, d in zip(lists, decided, strict=True)])
        write_results(lake, [("selection_decisions", rows, keys),
                             ("selection_runs", _meta(dataset, run, techniques, settings), keys)], wait=wait)
    return table
