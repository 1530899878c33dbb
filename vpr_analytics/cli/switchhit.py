"""`vpr evidence` (docs/methods.md §3 per-bin table) and `vpr switchhit` (docs/methods.md §4)."""

from __future__ import annotations

from typing import Any

import click
import polars as pl

from ..analytics.evidence import CALIBRATIONS, EVIDENCES, LIKELIHOODS, EvidenceConfig, evidence_table
from ..analytics.folds import FOLD_ORDERS
from ..analytics.switchhit import ORDERS, RANKINGS, REFERENCES, SwitchHitConfig, switchhit_decisions
from ..analytics.switchhit_report import (
    member_outcomes,
    run_id,
    save_decisions,
    switchhit_combinations,
    switchhit_comparison,
    switchhit_pr_curve,
    switchhit_summary,
)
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

EVIDENCE_COLUMNS = ["fold", "bin", "z_lower", "z_upper", "n_bin", "n_match_bin", "prior_match", "likelihood_match",
                    "likelihood_mismatch", "posterior_match", "bayes_factor"]
COMBINATION_COLUMNS = ["rank", "techniques", "n_correct", "gain_queries", "z", "p_holm", "significant"]
COMPARE_COLUMNS = ["system", "n_correct", "accuracy", "accuracy_low", "accuracy_high", "z", "p_value", "p_holm",
                   "significant"]


def evidence_options(f: Any) -> Any:
    """The docs/methods.md §3 flags shared by both commands (defaults as docs/methods.md states them)."""
    for opt in reversed([
        click.option("--bins", type=int, default=10, show_default=True, help="Number of equal bins B of z."),
        click.option("--likelihood", type=click.Choice(LIKELIHOODS), default="bayes", show_default=True,
                     help="bayes: smoothed (W_b + alpha)/(W + alpha B); thesis: W_b / X_b."),
        click.option("--alpha", type=float, default=1.0, show_default=True, help="Smoothing of the bayes likelihood."),
        click.option("--calibration", type=click.Choice(CALIBRATIONS), default="minmax", show_default=True,
                     help="minmax: training min-max, clipped; raw: score clipped to [0, 1]."),
        click.option("--evidence", type=click.Choice(EVIDENCES), default="top1", show_default=True,
                     help="top1: top-1 score; margin: top-1 minus top-2 score."),
        click.option("--fold-order", type=click.Choice(FOLD_ORDERS), default="contiguous", show_default=True),
        click.option("--seed", type=int, default=0, show_default=True, help="Seed of --fold-order random."),
    ]):
        f = opt(f)
    return f


@click.command("evidence")
@dataset_option()
@click.option("--technique", "-t", required=True, help="Technique id.")
@evidence_options
@click.option("--folds", type=int, default=None, help="Cross-validation folds K (default: train on the whole dataset).")
@click.option("--fold", type=int, default=None, help="Show only the model of fold F (trained on the other folds).")
@format_option
@pass_ctx
def evidence_command(ctx: Context, dataset: str, technique: str, bins: int, likelihood: str, alpha: float,
                     calibration: str, evidence: str, fold_order: str, seed: int, folds: int | None,
                     fold: int | None, fmt: str) -> None:
    """Per-bin evidence of one technique (docs/methods.md §3): counts, prior, likelihoods, posterior, Bayes factor."""
    ds = require_dataset(ctx, dataset)
    techs = require_techniques(ctx, ds, [technique])
    if len(techs) != 1:
        raise VprError(f"--technique takes one technique id, got {technique!r}")
    tech = techs[0]
    config = EvidenceConfig(bins=bins, likelihood=likelihood, alpha=alpha, calibration=calibration, evidence=evidence)
    emit(evidence_table(ctx.engine, ds, tech, config, folds=folds, fold=fold, fold_order=fold_order, seed=seed), fmt,
         title=f"evidence of {tech} on {ds}", columns=EVIDENCE_COLUMNS)


@click.command("switchhit")
@dataset_option()
@click.option("--techniques", "-t", default=None,
              help="Ordered techniques A,B,C (first = primary); with --all-combinations the candidates (default all).")
@click.option("--threshold", type=float, default=0.5, show_default=True, help="Accept a match if its posterior > theta.")
@click.option("--folds", type=int, default=4, show_default=True, help="Cross-validation folds K.")
@evidence_options
@click.option("--ranking", type=click.Choice(RANKINGS), default="query", show_default=True,
              help="query: rank alternatives by P(C_AB) of the query; dataset: by the training folds' C_BA.")
@click.option("--reference", type=click.Choice(REFERENCES), default="primary", show_default=True,
              help="A in P(C_AB) (and C_BA): the primary, or the current technique.")
@click.option("--order", type=click.Choice(ORDERS), default="complementarity", show_default=True,
              help="sequential: try in list order (thesis Algorithm 1), ignoring --ranking.")
@click.option("--decisions", "show_decisions", is_flag=True, help="Print the per-query decisions.")
@click.option("--compare", is_flag=True,
              help="Print SwitchHit vs each member: accuracy with its Wilson interval, AUC-PR, EP, McNemar Z, exact p "
                   "and Holm's p_holm over the members.")
@click.option("--pr-curve", "pr_curve", is_flag=True,
              help="Print the PR curves: SwitchHit's posterior as score, each member's top-1 score.")
@click.option("--all-combinations", "combo_size", type=int, default=None,
              help="Run every combination of N techniques, each member as primary, ranked by gain.")
@click.option("--save/--no-save", default=True, show_default=True, help="Write the decisions to the lake.")
@format_option
@pass_ctx
def switchhit_command(ctx: Context, dataset: str, techniques: str | None, threshold: float, folds: int, bins: int,
                      likelihood: str, alpha: float, calibration: str, evidence: str, fold_order: str, seed: int,
                      ranking: str, reference: str, order: str, show_decisions: bool, compare: bool, pr_curve: bool,
                      combo_size: int | None, save: bool, fmt: str) -> None:
    """SwitchHit (docs/methods.md §4): primary first, switch while the posterior is <= theta."""
    ds = require_dataset(ctx, dataset)
    config = SwitchHitConfig(threshold=threshold, folds=folds, fold_order=fold_order, seed=seed, bins=bins,
                             likelihood=likelihood, alpha=alpha, calibration=calibration, evidence=evidence,
                             ranking=ranking, reference=reference, order=order)
    config.validate()
    if combo_size is not None:
        techs = _techniques(ctx, ds, techniques, minimum=2, default_all=True)
        ranking_frame, decisions = switchhit_combinations(ctx.engine, ds, techs, combo_size, config)
        if save:
            save_decisions(ctx.lake, ds, decisions, techs, config, run=run_id(techs, config, f"all{combo_size}"),
                           wait=not ctx.no_wait)
        emit(ranking_frame, fmt, title=f"SwitchHit, every {combo_size}-combination on {ds}",
             columns=COMBINATION_COLUMNS)
        wins = ranking_frame.filter(pl.col("gain_queries") > 0)
        note(f"SwitchHit beat its best member in {wins.height} of {ranking_frame.height} runs "
             f"({wins.filter(pl.col('significant')).height} significantly: exact p, Holm over the "
             f"{ranking_frame.height} runs; {wins.filter(pl.col('z_significant')).height} with |Z| >= 1.96)")
        return
    techs = _techniques(ctx, ds, techniques, minimum=2)
    decisions = switchhit_decisions(ctx.engine, ds, techs, config)
    if save:
        save_decisions(ctx.lake, ds, decisions, techs, config, run=run_id(techs, config), wait=not ctx.no_wait)
    members = member_outcomes(ctx.engine, ds, techs)
    table, line = switchhit_comparison(ctx.engine, decisions, members, techs, with_metrics=compare)
    if show_decisions:
        emit(decisions, fmt)
    elif pr_curve:
        emit(switchhit_pr_curve(ctx.engine, decisions, members), fmt, title=f"PR curves on {ds}")
    elif compare:
        emit(table, fmt, title=f"SwitchHit vs its members on {ds} (McNemar: first = switchhit; Holm over the members)",
             columns=COMPARE_COLUMNS)
    else:
        emit(switchhit_summary(decisions, members, techs), fmt, title=f"SwitchHit {','.join(techs)} on {ds}")
    note(line)


def _techniques(ctx: Context, ds: str, names: str | None, *, minimum: int, default_all: bool = False) -> list[str]:
    if not names and not default_all:
        raise VprError("give --techniques A,B,... (the first is the primary)")
    techs = require_techniques(ctx, ds, [names] if names else None)
    if names:
        given = [n.strip() for n in names.split(",") if n.strip()]
        if len(given) != len(techs):
            raise VprError(f"--techniques lists a technique more than once: {names}")
    if len(techs) < minimum:
        raise VprError(f"SwitchHit needs at least {minimum} techniques, got {len(techs)}: {', '.join(techs) or 'none'}")
    return techs


def register(group: click.Group) -> None:
    group.add_command(evidence_command)
    group.add_command(switchhit_command)
