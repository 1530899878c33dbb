"""`vpr vote`: universal voting schemes over technique ballots (docs/methods.md §6)."""

from __future__ import annotations

import warnings

import click

from ..analytics import voting
from ..analytics.folds import FOLD_ORDERS
from ..analytics.voting.folds import adaptive_choices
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

PAIR_DEFAULT = ["first", "second", "n_first_only", "n_second_only", "z", "p_value", "p_holm", "significant"]
SUMMARY_DEFAULT = ["scheme", "n_correct", "accuracy", "accuracy_low", "accuracy_high", "auc_pr", "ep", "n_voters"]


def _n_queries(ctx: Context, dataset: str) -> int:
    rows = ctx.engine.query("SELECT n_queries FROM datasets WHERE dataset = $dataset", {"dataset": dataset})
    return int(rows["n_queries"][0])


def _schemes(ctx: Context, dataset: str, spec: str, folds: int) -> list[str]:
    """The schemes asked for; `all` leaves out the fold-based ones when there are too few queries."""
    schemes = voting.parse_schemes(spec)
    asked_all = any(p.strip().lower() == "all" for p in spec.split(","))
    if asked_all and _n_queries(ctx, dataset) < folds:
        note(f"leaving out {', '.join(voting.EXTRA_SCHEMES)}: dataset {dataset} has fewer queries than --folds {folds}")
        schemes = [s for s in schemes if s not in voting.EXTRA_SCHEMES]
    return schemes


@click.command("vote")
@dataset_option()
@click.option("--techniques", "-t", multiple=True,
              help="Voters, comma-separated or repeated (default: all of the dataset's techniques).")
@click.option("--scheme", default="all", show_default=True,
              help=f"One of {', '.join(voting.ALL_SCHEMES)}, a comma list, or all.")
@click.option("--top-k", "top_k", type=int, default=voting.DEFAULT_TOP_K, show_default=True,
              help="Ballot depth K: each voter ranks its top-K references.")
@click.option("--folds", type=int, default=4, show_default=True,
              help="Cross-validation folds for weighted_* (voter weights) and adaptive (scheme choice).")
@click.option("--fold-order", type=click.Choice(FOLD_ORDERS), default="contiguous", show_default=True,
              help="How queries are split into folds.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of --fold-order random.")
@click.option("--decisions", is_flag=True, help="Print the per-query winners instead of the summary.")
@click.option("--significance", is_flag=True,
              help="Print McNemar Z, exact p and Holm's p_holm for every pair of schemes once, and each scheme "
                   "against the best single technique and MPF, instead.")
@format_option
@pass_ctx
def vote_command(ctx: Context, dataset: str, techniques: tuple[str, ...], scheme: str, top_k: int, folds: int,
                 fold_order: str, seed: int, decisions: bool, significance: bool, fmt: str) -> None:
    """Elect a reference per query by voting among techniques; print accuracy, AUC-PR, EP per scheme."""
    ds = require_dataset(ctx, dataset)
    voters = require_techniques(ctx, ds, techniques)
    if not techniques:
        note(f"voting with all {len(voters)} techniques of {ds}: {', '.join(voters)}")
    config = voting.VoteConfig(top_k=top_k, folds=folds, fold_order=fold_order, seed=seed)
    schemes = _schemes(ctx, ds, scheme, folds)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        per_query = voting.vote_decisions(ctx.engine, ds, voters, schemes, config)
        summary = voting.vote_summary(ctx.engine, per_query, n_voters=len(voters), top_k=top_k)
    for w in caught:
        note(str(w.message))
    run = voting.write_vote(ctx.lake, ds, voters, config, summary, per_query, wait=not ctx.no_wait)
    if "adaptive" in schemes and set(voting.THESIS_SCHEMES) <= set(schemes):
        picks = adaptive_choices(per_query, config)
        note("adaptive chose " + ", ".join(f"fold {f}: {s}" for f, s in picks.select("fold", "scheme").rows()))
    note(f"results stored in vote_summary and vote_decisions as run {run}")
    if decisions:
        emit(per_query.select(voting.DECISION_COLUMNS), fmt)
    elif significance:
        table = voting.vote_significance(ctx.engine, per_query, ds, voters, config)
        from ..analytics.leaderboard import best_technique

        mpf = (f" and mpf (the {min(3, len(voters))} voters with the best training-fold accuracy fused, --folds "
               f"{folds})" if voting.MPF in table["second"].to_list() else " (no MPF: fewer queries than --folds)")
        note(f"references: {best_technique(ctx.engine, ds)} (the best single technique of {ds}){mpf}")
        emit(table, fmt, title=f"Voting on {ds}: each pair once (first = the better), then each scheme against the "
                               "best single technique and MPF; significant = p_holm < 0.05", columns=PAIR_DEFAULT)
    else:
        emit(summary, fmt, columns=SUMMARY_DEFAULT)


def register(group: click.Group) -> None:
    group.add_command(vote_command)
