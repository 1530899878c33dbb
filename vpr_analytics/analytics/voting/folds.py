"""Voting beyond the thesis (docs/methods.md §6): voter weights and scheme choice from k-fold training folds.

Each query is decided with what its training folds (every other fold) say: a voter's weight
is the number of training queries it gets right (SQL voting/voter_weights: its training
accuracy times the training size, which is the same for every voter of a fold, so the order
of weighted tallies is that of accuracy-weighted ones and the sums stay exact integers); the
adaptive scheme applies to a held-out fold the thesis scheme with the best training accuracy
(ties -> the order of THESIS_SCHEMES). Adaptive chooses among the unweighted schemes only: the weighted ones would
take their weights from the held-out fold when scored on a training fold.
"""

from __future__ import annotations

import polars as pl

from ...sqlpipeline import Pipeline
from ..folds import fold_frame
from .schemes import THESIS_SCHEMES, WEIGHTS, VoteConfig


def query_folds(query_ids: pl.Series, config: VoteConfig) -> pl.DataFrame:
    """(query_id, fold) for the queries given, with the config's fold scheme."""
    ids = query_ids.unique().sort().to_numpy()
    return fold_frame(ids, config.folds, config.fold_order, config.seed)


def add_weight_step(p: Pipeline, dataset: str, query_ids: pl.Series, config: VoteConfig) -> str:
    """The voters' weights (voting/voter_weights: voter, query_id, weight, training_accuracy) as the
    step vote_weights of a profile's pipeline `p` (whose vote_voters it reads)."""
    p.frame("vote_folds", query_folds(query_ids, config))
    return p.step(WEIGHTS, "voting/voter_weights", dataset=dataset, materialise=True)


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
