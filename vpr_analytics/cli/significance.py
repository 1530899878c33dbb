"""`vpr mcnemar`: significance of the difference of every pair of techniques (docs/methods.md §7)."""

from __future__ import annotations

import click
import polars as pl

from ..analytics.significance import mcnemar_pairs, technique_outcomes
from ..results import write_result
from .common import Context, emit, format_option, pass_ctx, require_dataset, require_techniques


@click.command("mcnemar")
@click.option("--dataset", "-d", required=True, help="Dataset id (as listed by `vpr datasets`).")
@click.option("--technique", "-t", "techniques", multiple=True,
              help="Only these techniques (repeat or comma-separate; default: all of the dataset).")
@format_option
@click.option("--save/--no-save", default=True, show_default=True, help="Also write the result table to the lake.")
@pass_ctx
def mcnemar_command(ctx: Context, dataset: str, techniques: tuple[str, ...], fmt: str, save: bool) -> None:
    """Every pair of techniques once (first = the better): N_sf, N_fs, Z, exact p, Holm's p_holm.

    Z = (N_sf - N_fs) / sqrt(N_sf + N_fs); p_value is the exact two-sided binomial p;
    significant = p_holm < 0.05 over the pairs shown; z_significant = |Z| >= 1.96 (the
    thesis's rule). See docs/methods.md §7.

    Example: vpr mcnemar --dataset corridor --technique netvlad,cohog,hog
    """
    ds = require_dataset(ctx, dataset)
    chosen = require_techniques(ctx, ds, techniques)
    outcomes = technique_outcomes(ctx.engine, ds)
    table = mcnemar_pairs(ctx.engine, outcomes, chosen)
    if save:
        full = table if not techniques else mcnemar_pairs(ctx.engine, outcomes, require_techniques(ctx, ds, None))
        write_result(ctx.lake, "mcnemar_pairs", full.with_columns(pl.lit(ds).alias("dataset")),
                     wait=not ctx.no_wait, dataset=ds)
    emit(table, fmt, title=f"McNemar on {ds}: each pair once, first = the better; significant = p_holm < 0.05")


def register(group: click.Group) -> None:
    group.add_command(mcnemar_command)
