"""Voting beyond the thesis (docs/methods.md §6): voter weights and scheme choice from k-fold training folds.

Each query is decided with what its training folds (every other fold) say: a voter's weight
is the number of training queries it gets right (its training accuracy times the training
size, which is the same for every voter of a fold, so the order of weighted tallies is that
of accuracy-weighted ones and the sums stay exact integers); the adaptive scheme applies to
a held-out fold the thesis scheme with the best training accuracy (ties -> the order of
THESIS_SCHEMES). Adaptive chooses among the unweighted schemes only: the weighted ones would
take their weights from the held-out fold when scored on a training fold.
"""

from __future__ import annotations

import polars as pl

from ..engine import Engine
from .folds import fold_frame
from .voting import THESIS_SCHEMES, VoteConfig


def query_folds(query_ids: pl.Series, config: VoteConfig) -> pl.DataFrame:
    """(query_id, fold) for the queries given, with the config's fold scheme."""
    ids = query_ids.unique().sort().to_numpy()
    return fold_frame(ids, config.folds, config.fold_order, config.seed)


def voter_weights(engine: Engine, dataset: str, voters: list[str], config: VoteConfig) -> pl.DataFrame:
    """(voter, query_id, weight, training_accuracy): voter = 1-based position in `voters`."""
    outcomes = engine.query(
        "SELECT technique, query_id, correct FROM outcomes WHERE dataset = $dataset AND list_contains($voters, technique)",
        {"dataset": dataset, "voters": voters},
    )
    folds = query_folds(outcomes["query_id"], config)
    per_fold = (
        outcomes.join(folds, on="query_id").group_by("technique", "fold")
        .agg(pl.col("correct").sum().alias("fold_correct"), pl.len().alias("fold_size"))
    )
    training = per_fold.with_columns(
        (pl.col("fold_correct").sum().over("technique") - pl.col("fold_correct")).alias("weight"),
        (pl.col("fold_size").sum().over("technique") - pl.col("fold_size")).alias("training_size"),
    )
    index = pl.DataFrame({"technique": voters, "voter": list(range(1, len(voters) + 1))},
                         schema={"technique": pl.String, "voter": pl.Int32})
    return (
        folds.join(training, on="fold").join(index, on="technique")
        .select("voter", "query_id", pl.col("weight").cast(pl.Int64),
                (pl.col("weight") / pl.col("training_size")).alias("training_accuracy"))
    )


def adaptive_choices(decisions: pl.DataFrame, config: VoteConfig) -> pl.DataFrame:
    """Per fold: the thesis scheme with the best training-fold accuracy (fold, scheme, training_accuracy)."""
    folds = query_folds(decisions["query_id"], config)
    order = pl.DataFrame({"scheme": list(THESIS_SCHEMES), "scheme_order": list(range(len(THESIS_SCHEMES)))})
    per_fold = (
        decisions.filter(pl.col("scheme").is_in(THESIS_SCHEMES)).join(folds, on="query_id")
        .group_by("scheme", "fold").agg(pl.col("correct").sum().alias("fold_correct"), pl.len().alias("fold_size"))
    )
    training = per_fold.with_columns(
        (pl.col("fold_correct").sum().over("scheme") - pl.col("fold_correct")).alias("training_correct"),
        (pl.col("fold_size").sum().over("scheme") - pl.col("fold_size")).alias("training_size"),
    ).join(order, on="scheme")
    return (
        training.sort(["fold", "training_correct", "scheme_order"], descending=[False, True, False])
        .group_by("fold", maintain_order=True).first()
        .select("fold", "scheme", (pl.col("training_correct") / pl.col("training_size")).alias("training_accuracy"))
    )


def adaptive_decisions(decisions: pl.DataFrame, config: VoteConfig) -> pl.DataFrame:
    """The adaptive scheme's rows: each held-out fold decided by its training folds' best scheme."""
    folds = query_folds(decisions["query_id"], config)
    chosen = adaptive_choices(decisions, config).select("fold", "scheme")
    return (
        decisions.join(folds, on="query_id").join(chosen, on=["fold", "scheme"], how="semi")
        .sort("query_id").drop("fold")
        .with_columns(pl.lit("adaptive").alias("scheme"), pl.lit(None, pl.Boolean).alias("has_condorcet_winner"))
    )
