"""`vpr confidence` and `vpr select` (docs/methods.md §12).

Their settings are declared once, in vpr_analytics/settings/analyses.py (ConfidenceSettings,
SelectSettings); the options are generated from them.
"""

from __future__ import annotations

import click
import polars as pl

from ..errors import VprError
from ..runs.confidence import run_confidence, run_select, run_select_combinations
from ..settings import ConfidenceSettings, SelectSettings
from .common import Context, emit, format_option, note, pass_ctx, require_dataset, require_techniques
from .options import dataset_option, option, save_option, settings_options

CONFIDENCE_COLUMNS = ["technique", "estimator", "auc_pr", "auroc", "ece", "brier"]
SELECT_COLUMNS = ["system", "n_correct", "accuracy", "accuracy_low", "accuracy_high", "cost", "oracle_gain_share",
                  "z", "p_value", "significant"]
COMBINATION_COLUMNS = ["rank", "techniques", "n_correct", "cost", "gain_queries", "oracle_gain_share", "z", "p_holm",
                       "significant"]


@click.command("confidence")
@dataset_option()
@option("--techniques", "-t", default=None, help="Techniques A,B,... (default: all of the dataset's).")
@settings_options(ConfidenceSettings)
@option("--reliability", is_flag=True, help="Print the reliability bins (n, mean p, accuracy) instead.")
@save_option("Write the table to the lake.")
@format_option
@pass_ctx
def confidence_command(ctx: Context, dataset: str, techniques: str | None, settings: ConfidenceSettings,
                       reliability: bool, save: bool, fmt: str) -> None:
    """How well top1, margin, ratio and zscore predict a correct match (docs/methods.md §12): AUC-PR, AUROC, ECE, Brier."""
    ds = require_dataset(ctx, dataset)
    techs = require_techniques(ctx, ds, [techniques] if techniques else None)
    if not techs:
        raise VprError(f"dataset {ds!r} has no technique")
    result = run_confidence(ctx.engine, ctx.lake, ds, techs, settings, save=save, wait=not ctx.no_wait)
    if reliability:
        emit(result.reliability, fmt, title=f"reliability of the {settings.calibration} calibration on {ds}")
        return
    emit(result.table, fmt, title=f"confidence estimators on {ds} ({settings.calibration} calibration, "
                                  f"{settings.folds} folds)", columns=CONFIDENCE_COLUMNS)
    best = result.table.filter(pl.col("auc_pr").is_not_nan()).group_by("estimator").agg(pl.col("auc_pr").mean())
    if best.height:
        top = best.sort(["auc_pr", "estimator"], descending=[True, False]).row(0, named=True)
        note(f"highest mean AUC-PR over the techniques: {top['estimator']} ({top['auc_pr']:.4f})")


@click.command("select")
@dataset_option()
@option("--techniques", "-t", default=None,
        help="Ordered techniques A,B,C (the cascade's order); with --all-combinations the candidates (default all).")
@settings_options(SelectSettings)
@option("--decisions", "show_decisions", is_flag=True, help="Print the per-query decisions.")
@option("--all-combinations", "combo_size", type=int, default=None,
        help="Run every subset of N techniques, ranked by gain over its best member.")
@save_option("Write the decisions to the lake.")
@format_option
@pass_ctx
def select_command(ctx: Context, dataset: str, techniques: str | None, settings: SelectSettings,
                   show_decisions: bool, combo_size: int | None, save: bool, fmt: str) -> None:
    """Calibrated selection (docs/methods.md §12): per query, the technique whose calibrated p is highest, or a cascade."""
    ds = require_dataset(ctx, dataset)
    if combo_size is not None:
        techs = _techniques(ctx, ds, techniques, default_all=True)
        table = run_select_combinations(ctx.engine, ctx.lake, ds, techs, combo_size, settings, save=save,
                                        wait=not ctx.no_wait)
        emit(table, fmt, title=f"calibrated selection ({settings.mode}), every {combo_size}-subset on {ds}",
             columns=COMBINATION_COLUMNS)
        wins = table.filter(pl.col("gain_queries") > 0)
        note(f"the selection beat its best member in {wins.height} of {table.height} subsets "
             f"({wins.filter(pl.col('significant')).height} significantly: exact p, Holm over the {table.height})")
        return
    techs = _techniques(ctx, ds, techniques)
    run = run_select(ctx.engine, ctx.lake, ds, techs, settings, save=save, wait=not ctx.no_wait)
    if show_decisions:
        emit(run.decisions, fmt)
        return
    emit(run.summary, fmt, title=f"calibrated selection ({settings.mode}, {settings.estimator}, "
                                 f"{settings.calibration}) {','.join(techs)} on {ds}", columns=SELECT_COLUMNS)
    me = run.summary.row(0, named=True)
    verdict = "significant" if me["significant"] else "not significant"
    note(f"{me['system']} vs the best member {me['best_member']}: {me['n_first_only']} vs {me['n_second_only']} "
         f"discordant queries, p = {me['p_value']:.3g} ({verdict})")


def _techniques(ctx: Context, ds: str, names: str | None, *, default_all: bool = False) -> list[str]:
    if not names and not default_all:
        raise VprError("give --techniques A,B,... (in the cascade's order)")
    techs = require_techniques(ctx, ds, [names] if names else None)
    if names:
        given = [n.strip() for n in names.split(",") if n.strip()]
        if len(given) != len(techs):
            raise VprError(f"--techniques lists a technique more than once: {names}")
    if len(techs) < 2:
        raise VprError(f"calibrated selection needs at least 2 techniques, got {len(techs)}: {', '.join(techs) or 'none'}")
    return techs


def register(group: click.Group) -> None:
    group.add_command(confidence_command)
    group.add_command(select_command)
