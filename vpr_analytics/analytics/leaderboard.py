"""The leaderboard of a dataset (docs/methods.md §14, first part): every system whose per-query
outcomes the lake holds (the view `system_outcomes`: each technique, each stored run of
SwitchHit, SwitchFuse and its baselines, fusion and every voting scheme), against the best
single technique.

Counts come from SQL (`leaderboard/rows`, `metrics/accuracy` and `leaderboard/best_technique`); Z, p, Holm and the
Wilson interval from `significance`. The rows (without the reference itself) are one Holm
family.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import polars as pl

from ..engine import Engine
from ..errors import VprError
from .significance import with_significance, with_wilson

TECHNIQUE = "technique"
ENSEMBLE_FAMILIES = ("switchhit", "switchfuse", "selection", "fusion", "voting")  # display order; others follow by name
COLUMNS = ["system", "family", "run_id", "n_queries", "n_correct", "accuracy", "accuracy_low", "accuracy_high",
           "cost", "delta", "delta_queries", "n_sf", "n_fs", "z", "p", "p_holm", "significant", "z_significant",
           "n_techniques", "reference"]
TABLE_COLUMNS = ["system", "family", "accuracy", "accuracy_low", "accuracy_high", "cost", "delta_queries", "p_holm",
                 "significant"]


@dataclass(frozen=True)
class Reference:
    """The best single technique of a dataset: highest accuracy, ties by id."""

    technique: str
    n_correct: int
    n_queries: int

    @property
    def accuracy(self) -> float:
        return self.n_correct / self.n_queries


def best_reference(engine: Engine, dataset: str) -> Reference:
    """The dataset's best single technique with its counts (SQL metrics/accuracy, then
    leaderboard/best_technique: one query)."""
    with engine.pipeline("best_technique") as p:
        p.step("technique_accuracy", "metrics/accuracy", dataset=dataset)
        p.step("best", "leaderboard/best_technique")
        row = p.fetch_one("best")
    if row.is_empty():
        raise VprError(f"dataset {dataset!r} has no technique outcomes in the lake (ingest it first)")
    return Reference(str(row["technique"][0]), int(row["n_correct"][0]), int(row["n_queries"][0]))


def best_technique(engine: Engine, dataset: str) -> str:
    """The id of the dataset's best single technique (highest accuracy, ties by id)."""
    return best_reference(engine, dataset).technique


def leaderboard(engine: Engine, dataset: str, *, latest: bool = False,
                families: Sequence[str] | None = None) -> pl.DataFrame:
    """Every system of `dataset`, sorted by accuracy desc, cost asc, system name (then family, run).

    Columns COLUMNS: n_correct of n_queries, accuracy with its Wilson 95 % interval, cost (mean
    techniques run per query), and against the best single technique (`reference`): delta
    (accuracy difference), delta_queries, n_sf (system right, reference wrong), n_fs, z, p,
    p_holm (Holm over the rows shown, the reference's own row left out) and significant
    (p_holm < 0.05). `latest`: only each system's latest run; `families`: only those families
    (the reference's row always stays).
    """
    ref = best_reference(engine, dataset)
    rows = engine.sql("leaderboard/rows", dataset=dataset, reference=ref.technique, latest_only=bool(latest))
    if families:
        wanted = list(dict.fromkeys(families))
        known = sorted(set(rows["family"].to_list()))
        unknown = [f for f in wanted if f not in known]
        if unknown:
            raise VprError(f"no system of family {unknown[0]!r} in dataset {dataset}; it has: {', '.join(known)}")
        rows = rows.filter(pl.col("family").is_in(wanted) | _is_reference(ref))
    is_ref = rows.select(_is_reference(ref)).to_series()
    board = with_significance(rows, first_only="n_sf", second_only="n_fs", p_name="p", in_family=~is_ref)
    board = with_wilson(board).with_columns(
        (pl.col("accuracy") - ref.accuracy).alias("delta"),
        (pl.col("n_correct") - ref.n_correct).alias("delta_queries"),
        pl.lit(ref.technique).alias("reference"),
    )
    return board.select(COLUMNS)


def _is_reference(ref: Reference) -> pl.Expr:
    return (pl.col("family") == TECHNIQUE) & (pl.col("system") == ref.technique)
