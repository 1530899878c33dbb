"""`vpr metrics` (per-technique metrics of docs/methods.md §1) and `vpr pr-curve` (the curve's points)."""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from contextlib import contextmanager

import click
import polars as pl

from ..analytics.metrics import (
    RECALL_BASES,
    pr_curve_points,
    queries_with_gt,
    technique_metrics,
    technique_outcomes,
)
from ..results import write_result
from .common import (
    Context,
    dataset_option,
    emit,
    format_option,
    note,
    pass_ctx,
    require_dataset,
    require_techniques,
)

recall_base_option = click.option(
    "--recall-base", type=click.Choice(RECALL_BASES), default="all", show_default=True,
    help="PR recall denominator: all = correct queries (VPR-Bench), queries = queries with non-empty GT.",
)


@contextmanager
def warnings_as_notes() -> Iterator[None]:
    """Show the library's warnings (undefined metrics) as one-line notes on stderr."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    for w in caught:
        note(str(w.message))


@click.command("metrics")
@dataset_option()
@click.option("--technique", "-t", "techniques", multiple=True,
              help="Technique id (repeatable or comma-separated; default: all of the dataset's).")
@recall_base_option
@click.option("--save/--no-save", default=True, show_default=True,
              help="Also write the table to the lake's technique_metrics result table.")
@format_option
@pass_ctx
def metrics_command(ctx: Context, dataset: str, techniques: tuple[str, ...], recall_base: str,
                    save: bool, fmt: str) -> None:
    """Accuracy, R@5/10/20, AUC-PR, PR0, RP100, EP, F1max and mAP, one row per technique."""
    ds = require_dataset(ctx, dataset)
    chosen = require_techniques(ctx, ds, techniques)
    with warnings_as_notes():
        # every technique is measured (mAP and R@N cost the same for one or all), so the
        # saved partition (dataset, recall base) is always complete
        frame = technique_metrics(ctx.engine, ds, recall_base=recall_base)
    if save:
        table = frame.with_columns(pl.lit(ds).alias("dataset"), pl.lit(recall_base).alias("recall_base"))
        write_result(ctx.lake, "technique_metrics", table, wait=not ctx.no_wait, dataset=ds, recall_base=recall_base)
    emit(frame.filter(pl.col("technique").is_in(chosen)), fmt,
         title=f"metrics of {ds} (recall base {recall_base})")


@click.command("pr-curve")
@dataset_option()
@click.option("--technique", "-t", "technique", required=True, help="Technique id.")
@recall_base_option
@format_option
@pass_ctx
def pr_curve_command(ctx: Context, dataset: str, technique: str, recall_base: str, fmt: str) -> None:
    """The PR curve's points (threshold ascending, the final point recall 0, precision 1 last)."""
    ds = require_dataset(ctx, dataset)
    (tech,) = require_techniques(ctx, ds, [technique])
    n_with_gt = queries_with_gt(ctx.engine, ds) if recall_base == "queries" else None
    with warnings_as_notes():
        points = pr_curve_points(ctx.engine, technique_outcomes(ctx.engine, ds, [tech]),
                                 recall_base=recall_base, n_with_gt=n_with_gt)
    emit(points.rename({"system": "technique"}), fmt, title=f"PR curve of {tech} on {ds}")


def register(group: click.Group) -> None:
    group.add_command(metrics_command)
    group.add_command(pr_curve_command)
