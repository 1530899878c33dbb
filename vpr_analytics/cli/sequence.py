"""`vpr seqmatch`: sequence matching of stored techniques (docs/methods.md §13).

Its settings (lengths, velocities, normalisation) are declared once
(vpr_analytics/settings/analyses.py SeqMatchSettings); the options are generated from them.
"""

from __future__ import annotations

import click

from ..runs.sequence import SWEEP_COLUMNS, run_seqmatch, run_sweep
from ..settings import SeqMatchSettings
from .common import Context, emit, format_option, note, pass_ctx, require_dataset, require_techniques
from .options import dataset_option, option, settings_options, technique_option


@click.command("seqmatch")
@dataset_option()
@technique_option(help="Source technique(s), comma-separated or repeated.", flags=("--techniques", "-t"))
@settings_options(SeqMatchSettings)
@option("--sweep", is_flag=True, help="Print R@1 per technique and length (against single-frame) instead; "
        "store nothing.")
@option("--replace", is_flag=True, help="Replace a sequence technique the dataset already holds.")
@format_option
@pass_ctx
def seqmatch_command(ctx: Context, dataset: str, techniques: tuple[str, ...], settings: SeqMatchSettings,
                     sweep: bool, replace: bool, fmt: str) -> None:
    """Store sequence techniques <T>_seq<L>: each score averaged along the diagonal over L frames (docs/methods.md §13)."""
    ds = require_dataset(ctx, dataset)
    given = [p.strip() for t in techniques for p in str(t).split(",") if p.strip()]
    if not given:
        raise click.UsageError("Missing option '--techniques' / '-t'.")
    chosen = [t for name in given for t in require_techniques(ctx, ds, [name])]  # one id per name, in order
    if sweep:
        table = run_sweep(ctx.engine, ctx.lake, ds, chosen, settings)
        emit(table, fmt, title=f"sequence matching sweep of {ds} (velocities {settings.velocities}, "
                               f"{settings.normalise}); nothing stored", columns=SWEEP_COLUMNS)
        return
    run = run_seqmatch(ctx.engine, ctx.lake, ds, chosen, settings, replace=replace, wait=not ctx.no_wait)
    if run.report.replaced:
        note(f"replaced {', '.join(run.report.replaced)}")
    if run.report.dropped_results:
        note(f"the stored results of {ds} were dropped (they may include a replaced technique, now different); "
             "rerun the analyses")
    note(f"stored {', '.join(run.report.techniques)} in dataset {ds} (scores, score_stats, outcomes, techniques)")
    emit(run.summary, fmt, title=f"sequence techniques of {ds} (velocities {settings.velocities}, "
                                 f"{settings.normalise})", columns=SWEEP_COLUMNS)


def register(group: click.Group) -> None:
    group.add_command(seqmatch_command)
