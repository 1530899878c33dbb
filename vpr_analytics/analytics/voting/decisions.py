"""Voting's decisions, summary, significance and lake writes (docs/methods.md §6, §7).

Voters are techniques, candidates reference ids; the profile (profile.py) and each scheme's
SQL (schemes.py) run in one pipeline; weighted schemes and adaptive scheme selection (beyond
the thesis) take their folds from folds.py.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from datetime import UTC, datetime

import polars as pl

from ...engine import Engine
from ...errors import VprError
from ...lake import Lake
from ...results import Result
from ...schema import schema
from ...settings.analyses import MpfSettings
from ..catalog import dataset_query_ids, dataset_techniques
from .folds import adaptive_decisions, add_weight_step, query_folds
from .profile import build_profile, check_vote_input
from .schemes import THESIS_SCHEMES, VoteConfig, parse_schemes, scheme_winners

DECISION_COLUMNS = ["query_id", "scheme", "winner_ref_id", "score", "correct"]
MPF = "mpf"  # the name of the MPF reference in vote_significance
DEFAULT_CONFIG = VoteConfig()


def ground_truth_pairs(engine: Engine, dataset: str) -> pl.DataFrame:
    return engine.query("SELECT query_id, ref_id FROM ground_truth WHERE dataset = $dataset", {"dataset": dataset})


def with_outcome(winners: pl.DataFrame, gt: pl.DataFrame, scheme: str, n_voters: int) -> pl.DataFrame:
    """Decision rows: score = summed confidence / voters (docs/methods.md §6), correct = winner in GT(q)."""
    hits = gt.select(pl.col("query_id").cast(pl.Int32), pl.col("ref_id").cast(pl.Int32).alias("winner_ref_id"),
                     pl.lit(True).alias("correct"))
    return winners.join(hits, on=["query_id", "winner_ref_id"], how="left").select(
        "query_id", pl.lit(scheme).alias("scheme"), "winner_ref_id",
        (pl.col("summed_confidence") / n_voters).alias("score"),
        pl.col("correct").fill_null(False), "has_condorcet_winner",
    )


def vote_decisions(engine: Engine, dataset: str, techniques: Sequence[str], schemes: Sequence[str],
                   config: VoteConfig = DEFAULT_CONFIG) -> pl.DataFrame:
    """One row per (scheme, query): query_id, scheme, winner_ref_id, score, correct, has_condorcet_winner.

    Rows follow `schemes`, then query id. `has_condorcet_winner` is null except for condorcet.
    The profile and every scheme run in one pipeline (the profile computed once).
    """
    schemes = parse_schemes(list(schemes))
    voters = check_vote_input(engine, dataset, techniques, config.top_k)
    gt = ground_truth_pairs(engine, dataset)
    done: dict[str, pl.DataFrame] = {}
    with build_profile(engine, dataset, voters, config.top_k) as profile:
        p = profile.pipeline
        for scheme in [s for s in THESIS_SCHEMES if s in schemes or "adaptive" in schemes]:
            done[scheme] = with_outcome(scheme_winners(p, scheme, config.top_k), gt, scheme, len(voters))
        weighted = [s for s in schemes if s.startswith("weighted_")]
        if weighted:
            add_weight_step(p, dataset, pl.Series(dataset_query_ids(engine, dataset, voters)), config)
            for scheme in weighted:
                done[scheme] = with_outcome(scheme_winners(p, scheme, config.top_k), gt, scheme, len(voters))
    if "adaptive" in schemes:
        done["adaptive"] = adaptive_decisions(pl.concat([done[s] for s in THESIS_SCHEMES]), config)
    return pl.concat([done[s] for s in schemes])


def vote_summary(engine: Engine, decisions: pl.DataFrame, *, n_voters: int, top_k: int) -> pl.DataFrame:
    """Per scheme: scheme, n_correct, accuracy, auc_pr, ep, condorcet_winner_share, n_queries,
    n_voters, top_k, accuracy_low, accuracy_high (the accuracy's Wilson 95 % interval; rows in
    the order of first appearance in `decisions`).

    n_correct out of n_queries are the thesis's "performance bounds" (radar charts).
    """
    from ..metrics import system_metrics
    from ..significance import with_wilson

    order = decisions["scheme"].unique(maintain_order=True)
    metrics = system_metrics(engine, decisions.select(pl.col("scheme").alias("system"), "query_id", "correct", "score"))
    share = decisions.group_by("scheme").agg(
        pl.when(pl.col("has_condorcet_winner").is_null().all()).then(None)
        .otherwise(pl.col("has_condorcet_winner").cast(pl.Float64).mean()).alias("condorcet_winner_share"))
    return (
        pl.DataFrame({"scheme": order})
        .join(metrics.rename({"system": "scheme"}), on="scheme", how="left", maintain_order="left")
        .join(share, on="scheme", how="left", maintain_order="left")
        .select("scheme", pl.col("n_correct").cast(pl.Int64), "accuracy", "auc_pr", "ep", "condorcet_winner_share",
                pl.col("n_queries").cast(pl.Int64), pl.lit(n_voters, pl.Int32).alias("n_voters"),
                pl.lit(top_k, pl.Int32).alias("top_k"))
        .pipe(with_wilson, after=None)
    )


def vote_significance(engine: Engine, decisions: pl.DataFrame, dataset: str | None = None,
                      voters: Sequence[str] | None = None, config: VoteConfig = DEFAULT_CONFIG) -> pl.DataFrame:
    """McNemar (docs/methods.md §7) for every pair of schemes once (first = the better) and, given
    the dataset and voters, each scheme against the dataset's best single technique and against
    MPF over the voters (the `min(mpf_size, voters)` with the best training-fold accuracy fused, folds of
    `config`; left out when there are fewer queries than folds); all rows are one Holm family.
    Columns PAIR_COLUMNS of `significance`."""
    from ..significance import comparison_family

    schemes = decisions["scheme"].unique(maintain_order=True).to_list()
    long = decisions.select(pl.col("scheme").alias("system"), "query_id", "correct")
    references: list[str] = []
    if dataset is not None:
        from .. import fusion
        from ..leaderboard import best_technique
        from ..significance import technique_outcomes

        best = best_technique(engine, dataset)
        long = pl.concat([long, technique_outcomes(engine, dataset, [best])], how="vertical_relaxed")
        references = [best]
        pool = list(voters) if voters else dataset_techniques(engine, dataset)
        if decisions["query_id"].n_unique() >= config.folds:  # MPF needs its training folds
            folds = query_folds(decisions["query_id"], config)
            fused, _ = fusion.mpf(engine, dataset, pool, folds, size=min(MpfSettings.mpf_size, len(pool)))
            long = pl.concat([long, fused.select(pl.lit(MPF).alias("system"), "query_id", "correct")],
                             how="vertical_relaxed")
            references.append(MPF)
    return comparison_family(engine, long, schemes, references)



def run_id(voters: Sequence[str], config: VoteConfig) -> str:
    """A stable id of a vote's voters and settings: v<voters>-k<K>-<10 hex digits>."""
    text = json.dumps({"techniques": list(voters), "top_k": config.top_k, "folds": config.folds,
                       "fold_order": config.fold_order, "seed": config.seed}, sort_keys=True)
    return f"v{len(voters)}-k{config.top_k}-{hashlib.sha1(text.encode()).hexdigest()[:10]}"


def write_vote(lake: Lake, dataset: str, voters: Sequence[str], config: VoteConfig, summary: pl.DataFrame,
               decisions: pl.DataFrame, *, wait: bool = True, extra: Sequence[Result] = ()) -> str:
    """Store the summary and decisions in vote_summary / vote_decisions (result tables), replacing
    the partitions (dataset, run, scheme) of the schemes given, both tables and the `extra`
    result partitions (what else the run stores) in one transaction."""
    run = run_id(voters, config)
    keys = [pl.lit(dataset).alias("dataset"), pl.lit(run).alias("run")]
    rows = summary.with_columns(*keys, pl.lit(list(voters), pl.List(pl.String)).alias("techniques"),
                                pl.lit(config.folds, pl.Int32).alias("folds"),
                                pl.lit(datetime.now(UTC)).alias("created_at"))
    per_query = decisions.with_columns(*keys)
    for table in ("vote_summary", "vote_decisions"):
        if schema(table).kind != "result":
            raise VprError(f"table {table} is not a result table")
    with lake.transaction(wait=wait) as tx:
        for scheme in summary["scheme"].to_list():
            for table in ("vote_summary", "vote_decisions"):
                tx.replace(table, dataset=dataset, run=run, scheme=scheme)
        tx.write("vote_summary", rows.select(schema("vote_summary").column_names), origin="vpr vote")
        tx.write("vote_decisions", per_query.select(schema("vote_decisions").column_names), origin="vpr vote")
        for table, data, partition in extra:
            if schema(table).kind != "result":
                raise VprError(f"table {table} is not a result table")
            tx.replace(table, **partition)
            tx.write(table, data, origin="vpr vote")
    return run
