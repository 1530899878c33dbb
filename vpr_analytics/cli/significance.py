"""`vpr mcnemar`: significance of the difference of every pair of techniques (docs/methods.md §7).

Several datasets (-d a -d b) list each dataset's pairs (a `dataset` column first); Holm's
family stays the pairs of one dataset.
"""

from __future__ import annotations

import click

from ..runs.pairs import run_mcnemar
from .common import Context, emit, format_option, pass_ctx, per_dataset, require_datasets, require_techniques
from .options import dataset_option, save_option, technique_option


@click.command("mcnemar")
@dataset_option(multiple=True)
@technique_option()
@format_option
@save_option()
@pass_ctx
def mcnemar_command(ctx: Context, datasets: tuple[str, ...], techniques: tuple[str, ...], fmt: str, save: bool) -> None:
    """Every pair of techniques once (first = the better): N_sf, N_fs, Z, exact p, Holm's p_holm.

    Z = (N_sf - N_fs) / sqrt(N_sf + N_fs); p_value is the exact two-sided binomial p;
    significant = p_holm < 0.05 over the pairs shown; z_significant = |Z| >= 1.96 (the
    thesis's rule). See docs/methods.md §7.

    Example: vpr mcnemar --dataset corridor --technique netvlad,cohog,hog
    """
    frames = []
    for ds in require_datasets(ctx, datasets):
        every = require_techniques(ctx, ds, None)
        chosen = require_techniques(ctx, ds, techniques) if techniques else every
        frames.append((ds, run_mcnemar(ctx.engine, ctx.lake, ds, chosen, every, save=save, wait=not ctx.no_wait)))
    shown = per_dataset(frames)
    emit(shown, fmt, title=f"McNemar on {', '.join(ds for ds, _ in frames)}: each pair once, first = the better; "
                           "significant = p_holm < 0.05")


def register(group: click.Group) -> None:
    group.add_command(mcnemar_command)
