"""`vpr leaderboard`: every system of a dataset against its best single technique (docs/methods.md §14)."""

from __future__ import annotations

import click

from ..analytics.leaderboard import TABLE_COLUMNS, leaderboard
from .common import Context, dataset_option, emit, format_option, note, pass_ctx, require_dataset


@click.command("leaderboard")
@dataset_option()
@click.option("--latest", is_flag=True, help="Only the latest run of each system (view system_outcomes_latest).")
@click.option("--family", "families", multiple=True,
              help="Only these families (technique, switchhit, switchfuse, fusion, voting; repeat or comma-separate).")
@format_option
@pass_ctx
def leaderboard_command(ctx: Context, dataset: str, latest: bool, families: tuple[str, ...], fmt: str) -> None:
    """Every system of the dataset (each technique, each stored run of SwitchHit, SwitchFuse,
    fusion and voting), sorted by accuracy, cost and name, against the best single technique.

    Columns: n_correct, accuracy with its Wilson 95 % interval (accuracy_low, accuracy_high),
    cost (techniques run per query), delta (accuracy minus the best technique's), n_sf / n_fs
    (queries only the system / only the best technique gets right), Z, exact p, p_holm (Holm
    over the rows), significant (p_holm < 0.05), z_significant (|Z| >= 1.96). See
    docs/methods.md §7 and §14.

    Example: vpr leaderboard --dataset spedtest --family voting,technique
    """
    ds = require_dataset(ctx, dataset)
    wanted = [f.strip() for v in families for f in v.split(",") if f.strip()]
    board = leaderboard(ctx.engine, ds, latest=latest, families=wanted or None)
    reference = board["reference"][0]
    emit(board, fmt, title=f"Leaderboard of {ds}: every system against {reference}, the best single technique; "
                           "significant = p_holm < 0.05", columns=TABLE_COLUMNS)
    runs = board.filter(board["family"] != "technique")
    if runs.is_empty():
        note(f"dataset {ds} has no stored ensemble run yet: run switchhit, switchfuse, fuse or vote (or vpr pipeline)")


def register(group: click.Group) -> None:
    group.add_command(leaderboard_command)
