"""What every run shares: warnings collected as notes, and the PR curve rows the report draws."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager

import polars as pl

from ..analytics.metrics import pr_curve_points
from ..engine import Engine
from ..results import Result
from ..settings import MetricsSettings


@contextmanager
def notes_of_warnings(notes: list[str]) -> Iterator[None]:
    """Append the message of every warning raised inside the block to `notes` (in order, once each)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    for w in caught:
        text = str(w.message)
        if text not in notes:
            notes.append(text)


def pr_curve_rows(engine: Engine, dataset: str, family: str, run: str, outcomes: pl.DataFrame, *,
                  recall_base: str = MetricsSettings.recall_base, n_with_gt: int | None = None) -> pl.DataFrame:
    """The PR curve points (docs/methods.md §1) of every system of `outcomes` (system, query_id,
    correct, score) as rows of the result table pr_curves: point = position on the curve. An
    undefined recall is stored as NaN without a warning (the run's own metrics warn of it)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        points = pr_curve_points(engine, outcomes, recall_base=recall_base, n_with_gt=n_with_gt)
    return points.with_columns(
        pl.lit(dataset).alias("dataset"), pl.lit(family).alias("family"), pl.lit(run).alias("run"),
        pl.lit(recall_base).alias("recall_base"),
        pl.int_range(pl.len(), dtype=pl.Int32).over("system").alias("point"),
    ).select("dataset", "family", "run", "system", "recall_base", "point", "threshold", "precision", "recall")


def curves_result(rows: pl.DataFrame, dataset: str, family: str, run: str | None = None,
                  system: str | None = None) -> Result:
    """The pr_curves partition (dataset, family[, run[, system]]) to replace with `rows`."""
    partition = {"dataset": dataset, "family": family}
    if run is not None:
        partition["run"] = run
        if system is not None:
            partition["system"] = system
    return ("pr_curves", rows, partition)
