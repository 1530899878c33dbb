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
              help="Also write the table to the lake's technique_metrics (or protocol_sweep) result table.")
@click.option("--sweep", "sweep", default=None, metavar="tolerance=N,..|radius=M,..",
              help="Instead: R@1 and R@5 of every technique recomputed from the stored top-5 lists for each "
                   "tolerance (frames; frame-aligned datasets) or radius (metres; datasets with positions), "
                   "e.g. tolerance=0,1,2,5,10 or radius=5,10,25,50.")
@format_option
@pass_ctx
def metrics_command(ctx: Context, dataset: str, techniques: tuple[str, ...], recall_base: str,
                    save: bool, sweep: str | None, fmt: str) -> None:
    """Accuracy, R@5/10/20, AUC-PR, PR0, RP100, EP, F1max and mAP, one row per technique."""
    ds = require_dataset(ctx, dataset)
    chosen = require_techniques(ctx, ds, techniques)
    if sweep is not None:
        sweep_command(ctx, ds, chosen, sweep, save, fmt)
        return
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


def sweep_command(ctx: Context, ds: str, chosen: list[str], spec: str, save: bool, fmt: str) -> None:
    """`vpr metrics --sweep ...`: the protocol sweep of docs/methods.md §11."""
    from ..analytics.protocol import UNITS, parse_sweep, protocol_sweep

    protocol, values = parse_sweep(spec)
    frame = protocol_sweep(ctx.engine, ds, protocol, values)
    if save:
        table = frame.with_columns(pl.lit(ds).alias("dataset"), pl.lit(protocol).alias("protocol"))
        write_result(ctx.lake, "protocol_sweep", table, wait=not ctx.no_wait, dataset=ds, protocol=protocol)
    value = pl.col("value").cast(pl.Int64) if protocol == "tolerance" else pl.col("value")
    shown = frame.filter(pl.col("technique").is_in(chosen)).select("technique", value.alias(protocol), "r_at_1", "r_at_5")
    emit(shown, fmt, title=f"R@1 and R@5 of {ds} by {protocol} ({UNITS[protocol]}), from the stored top-5 lists")


def register(group: click.Group) -> None:
    group.add_command(metrics_command)
    group.add_command(pr_curve_command)
