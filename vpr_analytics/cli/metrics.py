"""`vpr metrics` (per-technique metrics of docs/methods.md §1) and `vpr pr-curve` (the curve's points).

Both take several datasets (-d a -d b): the rows of each, with a `dataset` column first.
"""

from __future__ import annotations

import click
import polars as pl

from ..analytics.metrics import pr_curve_points, queries_with_gt, technique_outcomes
from ..runs.common import notes_of_warnings
from ..runs.metrics import run_metrics, run_sweep
from ..settings import MetricsSettings
from .common import (
    Context,
    emit,
    format_option,
    note,
    pass_ctx,
    per_dataset,
    require_datasets,
    require_techniques,
)
from .options import dataset_option, option, save_option, settings_options, technique_option


@click.command("metrics")
@dataset_option(multiple=True)
@technique_option(help="Technique id (repeatable or comma-separated; default: all of the dataset's).")
@settings_options(MetricsSettings)
@save_option("Also write the table to the lake's technique_metrics (or protocol_sweep) result table.")
@option("--sweep", "sweep", default=None, metavar="tolerance=N,..|radius=M,..",
        help="Instead: R@1 and R@5 of every technique recomputed from the stored top-5 lists for each "
             "tolerance (frames; frame-aligned datasets) or radius (metres; datasets with positions), "
             "e.g. tolerance=0,1,2,5,10 or radius=5,10,25,50.")
@format_option
@pass_ctx
def metrics_command(ctx: Context, datasets: tuple[str, ...], techniques: tuple[str, ...], settings: MetricsSettings,
                    save: bool, sweep: str | None, fmt: str) -> None:
    """Accuracy, R@5/10/20, AUC-PR, PR0, RP100, EP, F1max and mAP, one row per technique."""
    dss = require_datasets(ctx, datasets)
    chosen = {ds: require_techniques(ctx, ds, techniques) for ds in dss}
    if sweep is not None:
        sweep_command(ctx, dss, chosen, sweep, save, fmt)
        return
    frames = []
    for ds in dss:
        run = run_metrics(ctx.engine, ctx.lake, ds, settings, save=save, wait=not ctx.no_wait)
        for text in run.notes:
            note(text)
        frames.append((ds, run.table.filter(pl.col("technique").is_in(chosen[ds]))))
    emit(per_dataset(frames), fmt, title=f"metrics of {', '.join(dss)} (recall base {settings.recall_base})")


@click.command("pr-curve")
@dataset_option(multiple=True)
@option("--technique", "-t", "technique", required=True, help="Technique id.")
@settings_options(MetricsSettings)
@format_option
@pass_ctx
def pr_curve_command(ctx: Context, datasets: tuple[str, ...], technique: str, settings: MetricsSettings,
                     fmt: str) -> None:
    """The PR curve's points (threshold ascending, the final point recall 0, precision 1 last)."""
    frames, tech = [], technique
    for ds in require_datasets(ctx, datasets):
        (tech,) = require_techniques(ctx, ds, [technique])
        base = settings.recall_base
        n_with_gt = queries_with_gt(ctx.engine, ds) if base == "queries" else None
        notes: list[str] = []
        with notes_of_warnings(notes):
            points = pr_curve_points(ctx.engine, technique_outcomes(ctx.engine, ds, [tech]),
                                     recall_base=base, n_with_gt=n_with_gt)
        for text in notes:
            note(text)
        frames.append((ds, points.rename({"system": "technique"})))
    emit(per_dataset(frames), fmt, title=f"PR curve of {tech} on {', '.join(ds for ds, _ in frames)}")


def sweep_command(ctx: Context, dss: list[str], chosen: dict[str, list[str]], spec: str, save: bool, fmt: str) -> None:
    """`vpr metrics --sweep ...`: the protocol sweep of docs/methods.md §11."""
    from ..analytics.protocol import UNITS, parse_sweep

    protocol, values = parse_sweep(spec)
    frames = []
    for ds in dss:
        frame = run_sweep(ctx.engine, ctx.lake, ds, protocol, values, save=save, wait=not ctx.no_wait)
        value = pl.col("value").cast(pl.Int64) if protocol == "tolerance" else pl.col("value")
        frames.append((ds, frame.filter(pl.col("technique").is_in(chosen[ds]))
                       .select("technique", value.alias(protocol), "r_at_1", "r_at_5")))
    emit(per_dataset(frames), fmt, title=f"R@1 and R@5 of {', '.join(dss)} by {protocol} ({UNITS[protocol]}), "
                                    "from the stored top-5 lists")


def register(group: click.Group) -> None:
    group.add_command(metrics_command)
    group.add_command(pr_curve_command)
