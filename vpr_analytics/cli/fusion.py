"""`vpr fuse` (score fusion of a fixed set) and `vpr switchfuse` (docs/methods.md §5)."""

from __future__ import annotations

import warnings
from pathlib import Path

import click
import polars as pl

from ..analytics import fusion
from ..analytics.metrics import system_metrics
from ..analytics.switchfuse import SUMMARY_COLUMNS, switchfuse, switchfuse_comparison, write_switchfuse
from ..analytics.switchhit import ORDERS, RANKINGS, REFERENCES, SwitchHitConfig
from ..analytics.units import load_units
from ..engine import Engine
from ..errors import VprError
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
from .switchhit import evidence_options


def _metrics_quietly(engine: Engine, outcomes: pl.DataFrame) -> pl.DataFrame:
    """system_metrics, its undefined-value warnings turned into notes."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        frame = system_metrics(engine, outcomes)
    for w in caught:
        note(str(w.message))
    return frame


@click.command("fuse")
@dataset_option()
@click.option("--techniques", "-t", multiple=True,
              help="Techniques to fuse, comma-separated or repeated (default: all of the dataset's).")
@click.option("--save/--no-save", default=True, show_default=True,
              help="Write the per-query decisions to the lake (fuse_decisions, fuse_runs).")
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
    fused = fusion.fuse_fixed(ctx.engine, ds, chosen)
    bound = fusion.exactness_note(fused, "fuse")
    if bound:
        note(bound)
    outcomes = fused.select(pl.lit("fuse").alias("system"), "query_id", "correct", pl.col("fused_score").alias("score"))
    summary = _metrics_quietly(ctx.engine, outcomes)
    row = summary.select("system", pl.lit(chosen, pl.List(pl.String)).alias("techniques"),
                         "n_correct", "accuracy", "auc_pr", "ep")
    if save:
        run = fusion.write_fuse(ctx.lake, ds, chosen, fused, wait=not ctx.no_wait)
        note(f"results stored in fuse_decisions and fuse_runs as run {run}")
    emit(row, fmt)


@click.command("switchfuse")
@dataset_option()
@click.option("--units", "units_file", type=click.Path(path_type=Path), default=None,
              help="TOML file of units (default: the thesis's units, shipped as vpr_analytics/fusion_units.toml).")
@click.option("--threshold", type=float, default=0.5, show_default=True,
              help="SwitchHit accepts a match if its posterior > theta.")
@click.option("--folds", type=int, default=4, show_default=True, help="Cross-validation folds K.")
@evidence_options
@click.option("--ranking", type=click.Choice(RANKINGS), default="query", show_default=True,
              help="SwitchHit's ranking of alternatives: query-level P(C_AB), or the training folds' C_BA.")
@click.option("--reference", type=click.Choice(REFERENCES), default="primary", show_default=True,
              help="A in P(C_AB): the primary, or the current technique.")
@click.option("--unit-order", type=click.Choice(ORDERS), default="complementarity", show_default=True,
              help="How a unit picks: SwitchHit's ranking, or sequential (the thesis's Algorithm 1, list order).")
@click.option("--mpf-size", type=int, default=3, show_default=True, help="How many techniques MPF fuses.")
@click.option("--decisions", is_flag=True, help="Print the per-query table instead of the summary.")
@click.option("--rescue", is_flag=True, help="Print the rescue analysis (thesis fig. 5.9) instead of the summary.")
@click.option("--compare", is_flag=True,
              help="Print each ensemble system against the best single technique and MPF: McNemar Z, exact p, "
                   "Holm's p_holm (docs/methods.md §7), instead of the summary.")
@click.option("--list", "list_queries", is_flag=True, help="With --rescue: list the rescued and lost queries.")
@format_option
@pass_ctx
def switchfuse_command(ctx: Context, dataset: str, units_file: Path | None, threshold: float, folds: int,
                       bins: int, likelihood: str, alpha: float, calibration: str, evidence: str, fold_order: str,
                       seed: int, ranking: str, reference: str, unit_order: str, mpf_size: int, decisions: bool,
                       rescue: bool, compare: bool, list_queries: bool, fmt: str) -> None:
    """SwitchFuse: each unit picks a technique per query by SwitchHit; the picks are fused (docs/methods.md §5).

    Prints one row per system: switchfuse, switchhit_<unit>, switchhit_union, mpf, fuse_all
    and each technique of the units. Results are written to the lake's switchfuse_* tables.
    """
    if sum((decisions, rescue, compare)) > 1:
        raise VprError("give one of --decisions, --rescue and --compare")
    if list_queries and not rescue:
        raise VprError("--list goes with --rescue")
    ds = require_dataset(ctx, dataset)
    units, source = load_units(units_file)
    config = SwitchHitConfig(threshold=threshold, folds=folds, fold_order=fold_order, seed=seed, bins=bins,
                             likelihood=likelihood, alpha=alpha, calibration=calibration, evidence=evidence,
                             ranking=ranking, reference=reference, order=unit_order)
    config.validate()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = switchfuse(ctx.engine, ds, units, config, mpf_size=mpf_size, source=source)
    for message in [*result.notes, *(str(w.message) for w in caught)]:
        note(message)
    write_switchfuse(ctx.lake, result, wait=not ctx.no_wait)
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
