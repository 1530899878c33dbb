"""`vpr vote`: universal voting schemes over technique ballots (docs/methods.md §6).

Its settings are declared once (vpr_analytics/settings/analyses.py VoteSettings: ballot depth
and the folds of the weighted and adaptive schemes); the options are generated from them.
"""

from __future__ import annotations

import click

from ..analytics import voting
from ..analytics.voting.folds import adaptive_choices
from ..runs.voting import run_vote
from ..settings import MpfSettings, VoteSettings
from .common import Context, emit, format_option, note, pass_ctx, require_dataset, require_techniques
from .options import dataset_option, option, settings_options

PAIR_DEFAULT = ["first", "second", "n_first_only", "n_second_only", "z", "p_value", "p_holm", "significant"]
SUMMARY_DEFAULT = ["scheme", "n_correct", "accuracy", "accuracy_low", "accuracy_high", "auc_pr", "ep", "n_voters"]
ALL = "all"


@click.command("vote")
@dataset_option()
@option("--techniques", "-t", multiple=True,
        help="Voters, comma-separated or repeated (default: all of the dataset's techniques).")
@option("--scheme", default=ALL, show_default=True,
        help=f"One of {', '.join(voting.ALL_SCHEMES)}, a comma list, or {ALL}.")
@settings_options(VoteSettings)
@option("--decisions", is_flag=True, help="Print the per-query winners instead of the summary.")
@option("--significance", is_flag=True,
        help="Print McNemar Z, exact p and Holm's p_holm for every pair of schemes once, and each scheme "
             "against the best single technique and MPF, instead.")
@format_option
@pass_ctx
def vote_command(ctx: Context, dataset: str, techniques: tuple[str, ...], scheme: str, settings: VoteSettings,
                 decisions: bool, significance: bool, fmt: str) -> None:
    """Elect a reference per query by voting among techniques; print accuracy, AUC-PR, EP per scheme."""
    ds = require_dataset(ctx, dataset)
    voters = require_techniques(ctx, ds, techniques)
    if not techniques:
        note(f"voting with all {len(voters)} techniques of {ds}: {', '.join(voters)}")
    run = run_vote(ctx.engine, ctx.lake, ds, voters, scheme, settings, wait=not ctx.no_wait)
    for text in run.notes:
        note(text)
    if "adaptive" in run.schemes and set(voting.THESIS_SCHEMES) <= set(run.schemes):
        picks = adaptive_choices(run.decisions, settings)
        note("adaptive chose " + ", ".join(f"fold {f}: {s}" for f, s in picks.select("fold", "scheme").rows()))
    note(f"results stored in vote_summary and vote_decisions as run {run.run}")
    if decisions:
        emit(run.decisions.select(voting.DECISION_COLUMNS), fmt)
    elif significance:
        table = voting.vote_significance(ctx.engine, run.decisions, ds, voters, settings)
        from ..analytics.leaderboard import best_technique

        size = min(MpfSettings.mpf_size, len(voters))
        mpf = (f" and mpf (the {size} voters with the best training-fold accuracy fused, --folds "
               f"{settings.folds})" if voting.MPF in table["second"].to_list() else " (no MPF: fewer queries than --folds)")
        note(f"references: {best_technique(ctx.engine, ds)} (the best single technique of {ds}){mpf}")
        emit(table, fmt, title=f"Voting on {ds}: each pair once (first = the better), then each scheme against the "
                               "best single technique and MPF; significant = p_holm < 0.05", columns=PAIR_DEFAULT)
    else:
        emit(run.summary, fmt, columns=SUMMARY_DEFAULT)


def register(group: click.Group) -> None:
    group.add_command(vote_command)
