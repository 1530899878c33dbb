"""`vpr leaderboard`: every system of a dataset against its best single technique (docs/methods.md §14).

Several datasets (-d a -d b) list each dataset's board (a `dataset` column first), each
against its own best technique.
"""

from __future__ import annotations

import click

from ..analytics.leaderboard import TABLE_COLUMNS
from ..runs.leaderboard import run_leaderboard
from .common import Context, emit, format_option, note, pass_ctx, require_datasets, with_dataset
from .options import dataset_option, option, save_option


@click.command("leaderboard")
@dataset_option(multiple=True)
@option("--latest", is_flag=True, help="Only the latest run of each system (view system_outcomes_latest).")
@option("--family", "families", multiple=True,
        help="Only these families (technique, switchhit, switchfuse, fusion, voting; repeat or comma-separate).")
@save_option("Also write the full leaderboard (every run and family) to the lake, for the report's findings.")
@format_option
@pass_ctx
def leaderboard_command(ctx: Context, datasets: tuple[str, ...], latest: bool, families: tuple[str, ...],
                        save: bool, fmt: str) -> None:
    """Every system of the dataset (each technique, each stored run of SwitchHit, SwitchFuse,
    calibrated selection, fusion and voting), sorted by accuracy, cost and name, against the best single technique.

    Columns: n_correct, accuracy with its Wilson 95 % interval (accuracy_low, accuracy_high),
    cost (techniques run per query), delta (accuracy minus the best technique's), n_sf / n_fs
    (queries only the system / only the best technique gets right), Z, exact p, p_holm (Holm
    over the rows), significant (p_holm < 0.05), z_significant (|Z| >= 1.96). See
    docs/methods.md §7 and §14.

    Example: vpr leaderboard --dataset spedtest --family voting,technique
    """
    wanted = [f.strip() for v in families for f in v.split(",") if f.strip()]
    frames = [(ds, run_leaderboard(ctx.engine, ctx.lake, ds, latest=latest, families=wanted or None, save=save,
                                   wait=not ctx.no_wait)) for ds in require_datasets(ctx, datasets)]
    if len(frames) == 1:
        board = frames[0][1]
        emit(board, fmt, title=f"Leaderboard of {frames[0][0]}: every system against {board['reference'][0]}, the "
                               "best single technique; significant = p_holm < 0.05", columns=TABLE_COLUMNS)
    else:
        emit(with_dataset(frames), fmt, title=f"Leaderboards of {', '.join(ds for ds, _ in frames)}: each against "
                                              "its best single technique; significant = p_holm < 0.05",
             columns=["dataset", *TABLE_COLUMNS])
    for ds, board in frames:
        if board.filter(board["family"] != "technique").is_empty():
            note(f"dataset {ds} has no stored ensemble run yet: run switchhit, switchfuse, fuse or vote "
                 "(or vpr pipeline)")


def register(group: click.Group) -> None:
    group.add_command(leaderboard_command)
