"""`vpr metrics` and `vpr metrics --sweep`: per-technique metrics and protocol sweeps, stored."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import polars as pl

from ..analytics.metrics import queries_with_gt, technique_metrics, technique_outcomes
from ..analytics.protocol import protocol_sweep
from ..engine import Engine
from ..lake import Lake
from ..results import technique_curves_run, write_results
from ..settings import MetricsSettings
from .common import curves_result, notes_of_warnings, pr_curve_rows


@dataclass
class MetricsRun:
    dataset: str
    table: pl.DataFrame  # TECHNIQUE_COLUMNS, one row per technique of the dataset
    notes: list[str] = field(default_factory=list)


def run_metrics(engine: Engine, lake: Lake, dataset: str, settings: MetricsSettings = MetricsSettings(), *,
                save: bool = True, wait: bool = True) -> MetricsRun:
    """The docs/methods.md §1 metrics of every technique of `dataset`; with `save`, the
    technique_metrics partition (dataset, recall base) and the techniques' PR curves."""
    settings.validate()
    notes: list[str] = []
    base = settings.recall_base
    with notes_of_warnings(notes):
        # every technique is measured (mAP and R@N cost the same for one or all), so the
        # saved partition (dataset, recall base) is always complete
        frame = technique_metrics(engine, dataset, recall_base=base)
        if save:
            n_with_gt = queries_with_gt(engine, dataset) if base == "queries" else None
            curves = pr_curve_rows(engine, dataset, "technique", technique_curves_run(base),
                                   technique_outcomes(engine, dataset), recall_base=base, n_with_gt=n_with_gt)
    if save:
        table = frame.with_columns(pl.lit(dataset).alias("dataset"), pl.lit(base).alias("recall_base"))
        write_results(lake, [("technique_metrics", table, {"dataset": dataset, "recall_base": base}),
                             curves_result(curves, dataset, "technique", technique_curves_run(base))], wait=wait)
    return MetricsRun(dataset, frame, notes)


def run_sweep(engine: Engine, lake: Lake, dataset: str, protocol: str, values: Sequence[float], *,
              save: bool = True, wait: bool = True) -> pl.DataFrame:
    """The protocol sweep of docs/methods.md §11 (technique, value, n_queries, r_at_1, r_at_5);
    with `save`, the protocol_sweep partition (dataset, protocol)."""
    frame = protocol_sweep(engine, dataset, protocol, values)
    if save:
        table = frame.with_columns(pl.lit(dataset).alias("dataset"), pl.lit(protocol).alias("protocol"))
        write_results(lake, [("protocol_sweep", table, {"dataset": dataset, "protocol": protocol})], wait=wait)
    return frame
