"""`vpr leaderboard`: every stored system against the best single technique, stored for the report."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import UTC, datetime

import polars as pl

from ..analytics.leaderboard import COLUMNS, leaderboard
from ..engine import Engine
from ..lake import Lake
from ..results import write_results


def run_leaderboard(engine: Engine, lake: Lake, dataset: str, *, latest: bool = False,
                    families: Sequence[str] | None = None, save: bool = True, wait: bool = True) -> pl.DataFrame:
    """The leaderboard of `dataset` (docs/methods.md §14), of the latest runs or some families
    only when asked; with `save`, the full leaderboard (every run, every family: Holm over all
    of them) as the dataset's partition of the result table leaderboard, rows in board order."""
    board = leaderboard(engine, dataset, latest=latest, families=families)
    if save:
        full = board if not latest and not families else leaderboard(engine, dataset)
        rows = full.with_row_index("position").select(
            pl.lit(dataset).alias("dataset"), pl.col("position").cast(pl.Int32), *COLUMNS,
            pl.lit(datetime.now(UTC)).alias("created_at"))
        write_results(lake, [("leaderboard", rows, {"dataset": dataset})], wait=wait)
    return board
