"""`vpr evidence` (docs/methods.md §3 per-bin table) and `vpr switchhit` (docs/methods.md §4).

Their settings are declared once, in vpr_analytics/settings/analyses.py (EvidenceTableSettings,
SwitchHitSettings); the options are generated from them.
"""

from __future__ import annotations

import click
import polars as pl

from ..analytics.evidence import evidence_table
from ..analytics.switchhit_report import switchhit_pr_curve
from ..errors import VprError
from ..runs.switching import run_switchhit, run_switchhit_combinations
from ..settings import EvidenceSettings, EvidenceTableSettings, SwitchHitSettings
from .common import Context, emit, format_option, note, pass_ctx, require_dataset, require_techniques
from .options import dataset_option, option, save_option, settings_options

EVIDENCE_COLUMNS = ["fold", "bin", "z_lower", "z_upper", "n_bin", "n_match_bin", "prior_match", "likelihood_match",
                    "likelihood_mismatch", "posterior_match", "bayes_factor"]
COMBINATION_COLUMNS = ["rank", "techniques", "n_correct", "gain_queries", "z", "p_holm", "significant"]
COMPARE_COLUMNS = ["system", "n_correct", "accuracy", "accuracy_low", "accuracy_high", "z", "p_value", "p_holm",
                   "significant"]


@click.command("evidence")
@dataset_option()
@option("--technique", "-t", required=True, help="Technique id.")
@settings_options(EvidenceTableSettings)
@option("--fold", type=int, default=None, help="Show only the model of fold F (trained on the other folds).")
@format_option
@pass_ctx
def evidence_command(ctx: Context, dataset: str, technique: str, settings: EvidenceTableSettings, fold: int | None,
                     fmt: str) -> None:
    """Per-bin evidence of one technique (docs/methods.md §3): counts, prior, likelihoods, posterior, Bayes factor."""
    ds = require_dataset(ctx, dataset)
    techs = require_techniques(ctx, ds, [technique])
    if len(techs) != 1:
        raise VprError(f"--technique takes one technique id, got {technique!r}")
    tech = techs[0]
    emit(evidence_table(ctx.engine, ds, tech, settings.part(EvidenceSettings), folds=settings.folds, fold=fold,
                        fold_order=settings.fold_order, seed=settings.seed), fmt,
         title=f"evidence of {tech} on {ds}", columns=EVIDENCE_COLUMNS)


@click.command("switchhit")
@dataset_option()
@option("--techniques", "-t", default=None,
        help="Ordered techniques A,B,C (first = primary); with --all-combinations the candidates (default all).")
@settings_options(SwitchHitSettings)
@option("--decisions", "show_decisions", is_flag=True, help="Print the per-query decisions.")
@option("--compare", is_flag=True,
        help="Print SwitchHit vs each member: accuracy with its Wilson interval, AUC-PR, EP, McNemar Z, exact p "
             "and Holm's p_holm over the members.")
@option("--pr-curve", "pr_curve", is_flag=True,
        help="Print the PR curves: SwitchHit's posterior as score, each member's top-1 score.")
@option("--all-combinations", "combo_size", type=int, default=None,
        help="Run every combination of N techniques, each member as primary, ranked by gain.")
@save_option("Write the decisions to the lake.")
@format_option
@pass_ctx
def switchhit_command(ctx: Context, dataset: str, techniques: str | None, settings: SwitchHitSettings,
                      show_decisions: bool, compare: bool, pr_curve: bool, combo_size: int | None, save: bool,
                      fmt: str) -> None:
    """SwitchHit (docs/methods.md §4): primary first, switch while the posterior is <= theta."""
    ds = require_dataset(ctx, dataset)
    if combo_size is not None:
        techs = _techniques(ctx, ds, techniques, minimum=2, default_all=True)
        ranking = run_switchhit_combinations(ctx.engine, ctx.lake, ds, techs, combo_size, settings, save=save,
                                             wait=not ctx.no_wait)
        emit(ranking, fmt, title=f"SwitchHit, every {combo_size}-combination on {ds}", columns=COMBINATION_COLUMNS)
        wins = ranking.filter(pl.col("gain_queries") > 0)
        note(f"SwitchHit beat its best member in {wins.height} of {ranking.height} runs "
             f"({wins.filter(pl.col('significant')).height} significantly: exact p, Holm over the "
             f"{ranking.height} runs; {wins.filter(pl.col('z_significant')).height} with |Z| >= 1.96)")
        return
    techs = _techniques(ctx, ds, techniques, minimum=2)
    run = run_switchhit(ctx.engine, ctx.lake, ds, techs, settings, save=save, wait=not ctx.no_wait,
                        with_metrics=compare)
    for text in run.notes:
        note(text)
    if show_decisions:
        emit(run.decisions, fmt)
    elif pr_curve:
        emit(switchhit_pr_curve(ctx.engine, run.decisions, run.members), fmt, title=f"PR curves on {ds}")
    elif compare:
        emit(run.comparison, fmt, title=f"SwitchHit vs its members on {ds} (McNemar: first = switchhit; Holm over "
                                        "the members)", columns=COMPARE_COLUMNS)
    else:
        emit(run.summary, fmt, title=f"SwitchHit {','.join(techs)} on {ds}")
    note(run.verdict)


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
