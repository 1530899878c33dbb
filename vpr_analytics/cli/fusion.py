"""`vpr fuse` (score fusion of a fixed set) and `vpr switchfuse` (docs/methods.md §5).

SwitchFuse's settings are declared once (vpr_analytics/settings/analyses.py SwitchFuseSettings:
SwitchHit's, MPF's and the units file); the options are generated from them.
"""

from __future__ import annotations

import click
import polars as pl

from ..analytics import fusion
from ..analytics.switchfuse import SUMMARY_COLUMNS, switchfuse_comparison
from ..errors import VprError
from ..runs.fusion import run_fuse, run_switchfuse
from ..settings import SwitchFuseSettings
from .common import Context, emit, format_option, note, pass_ctx, require_dataset, require_techniques
from .options import dataset_option, option, save_option, settings_options


@click.command("fuse")
@dataset_option()
@option("--techniques", "-t", multiple=True,
        help="Techniques to fuse, comma-separated or repeated (default: all of the dataset's).")
@save_option("Write the per-query decisions to the lake (fuse_decisions, fuse_runs).")
@format_option
@pass_ctx
def fuse_command(ctx: Context, dataset: str, techniques: tuple[str, ...], save: bool, fmt: str) -> None:
    """Fuse a fixed set of techniques for every query: normalise, sum, argmax (docs/methods.md §5).

    The per-query decisions are stored as run <techniques>-<hash> (system fuse:<t1>+<t2>+...
    in the view system_outcomes and `vpr leaderboard`).
    """
    ds = require_dataset(ctx, dataset)
    chosen = require_techniques(ctx, ds, techniques)
    if not techniques:
        note(f"fusing all {len(chosen)} techniques of {ds}: {', '.join(chosen)}")
    run = run_fuse(ctx.engine, ctx.lake, ds, chosen, save=save, wait=not ctx.no_wait)
    for text in run.notes:
        note(text)
    if run.run is not None:
        note(f"results stored in fuse_decisions and fuse_runs as run {run.run}")
    emit(run.row, fmt)


@click.command("switchfuse")
@dataset_option()
@settings_options(SwitchFuseSettings)
@option("--decisions", is_flag=True, help="Print the per-query table instead of the summary.")
@option("--rescue", is_flag=True, help="Print the rescue analysis (thesis fig. 5.9) instead of the summary.")
@option("--compare", is_flag=True,
        help="Print each ensemble system against the best single technique and MPF: McNemar Z, exact p, "
             "Holm's p_holm (docs/methods.md §7), instead of the summary.")
@option("--list", "list_queries", is_flag=True, help="With --rescue: list the rescued and lost queries.")
@format_option
@pass_ctx
def switchfuse_command(ctx: Context, dataset: str, settings: SwitchFuseSettings, decisions: bool, rescue: bool,
                       compare: bool, list_queries: bool, fmt: str) -> None:
    """SwitchFuse: each unit picks a technique per query by SwitchHit; the picks are fused (docs/methods.md §5).

    Prints one row per system: switchfuse, switchhit_<unit>, switchhit_union, mpf, fuse_all
    and each technique of the units. Results are written to the lake's switchfuse_* tables.
    """
    if sum((decisions, rescue, compare)) > 1:
        raise VprError("give one of --decisions, --rescue and --compare")
    if list_queries and not rescue:
        raise VprError("--list goes with --rescue")
    ds = require_dataset(ctx, dataset)
    run = run_switchfuse(ctx.engine, ctx.lake, ds, settings, wait=not ctx.no_wait)
    for message in run.notes:
        note(message)
    result = run.result
    if decisions:
        emit(result.decisions.drop("n_fused"), fmt)
    elif rescue and list_queries:
        listed = (result.rescue.filter(pl.col("status").is_in(["rescued", "lost"]))
                  .join(result.decisions.select("query_id", "fold", *[u.name for u in result.units],
                                                "fused_ref_id"), on="query_id")
                  .select("query_id", "fold", "status", *[u.name for u in result.units], "n_selected",
                          "n_selected_correct", "fused_ref_id", "fused_correct"))
        emit(listed, fmt)
    elif rescue:
        emit(fusion.rescue_counts(result.rescue), fmt)
    elif compare:
        table = switchfuse_comparison(ctx.engine, result)
        emit(table, fmt, title=f"SwitchFuse on {ds}: each system against the best single technique and MPF "
                               "(first = the system); significant = p_holm < 0.05",
             columns=["first", "second", "n_first_only", "n_second_only", "z", "p", "p_holm", "significant"])
    else:
        emit(result.summary.select(SUMMARY_COLUMNS), fmt)


def register(group: click.Group) -> None:
    group.add_command(fuse_command)
    group.add_command(switchfuse_command)
