"""Universal voting schemes over technique ballots (docs/methods.md §6), set-based for all queries at once.

Voters are techniques, candidates reference ids. `voting/ballots` builds the profile (each
voter's top-K ballot plus its confidence for every candidate), registered as `vote_ballots`;
`voting/candidates` its per-candidate tallies (`vote_candidates`); each scheme is one SQL
statement over those views, IRV one statement per round over all undecided queries.
Weighted schemes and adaptive scheme selection (beyond the thesis) live in `voting_folds`.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from collections.abc import Sequence
from datetime import UTC, datetime

import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..lake import Lake
from ..results import Result
from ..schema import schema
from ..settings.analyses import MpfSettings, VoteSettings
from .catalog import dataset_techniques

VoteConfig = VoteSettings  # ballot depth and folds (docs/methods.md §6), declared in vpr_analytics/settings/
DEFAULT_TOP_K = VoteSettings.top_k

THESIS_SCHEMES = ("plurality", "borda", "condorcet", "contingent", "irv")
EXTRA_SCHEMES = ("weighted_plurality", "weighted_borda", "adaptive")
ALL_SCHEMES = THESIS_SCHEMES + EXTRA_SCHEMES
WINNER_COLUMNS = ["query_id", "winner_ref_id", "summed_confidence", "has_condorcet_winner"]
DECISION_COLUMNS = ["query_id", "scheme", "winner_ref_id", "score", "correct"]
BALLOTS_VIEW, CANDIDATES_VIEW, IRV_VIEW, WEIGHTS_VIEW = "vote_ballots", "vote_candidates", "vote_irv", "vote_weights"
MPF = "mpf"  # the name of the MPF reference in vote_significance


def parse_schemes(text: str | Sequence[str]) -> list[str]:
    """Scheme names from `"all"`, one name, or a comma list; unknown names raise VprError."""
    parts = [p.strip() for p in (text.split(",") if isinstance(text, str) else text) if p.strip()]
    if not parts:
        raise VprError(f"no voting scheme given; choose from {', '.join(ALL_SCHEMES)} or all")
    out: list[str] = []
    for part in parts:
        names = list(ALL_SCHEMES) if part.lower() == "all" else [part.lower()]
        for name in names:
            if name not in ALL_SCHEMES:
                raise VprError(f"unknown voting scheme {part!r}; choose from {', '.join(ALL_SCHEMES)} or all")
            if name not in out:
                out.append(name)
    return out


def check_vote_input(engine: Engine, dataset: str, techniques: Sequence[str], top_k: int) -> list[str]:
    """The voters after checks: K >= 1, at least two voters, every technique in the dataset."""
    if top_k < 1:
        raise VprError(f"--top-k must be at least 1, got {top_k}")
    voters = list(dict.fromkeys(techniques))
    known = dataset_techniques(engine, dataset)
    if not known:
        raise VprError(f"dataset {dataset!r} has no techniques in the lake (ingest it first)")
    unknown = [t for t in voters if t not in known]
    if unknown:
        raise VprError(f"unknown technique {unknown[0]!r} in dataset {dataset}; it has: {', '.join(known)}")
    if len(voters) < 2:
        raise VprError(f"voting needs at least two voters (techniques), got {len(voters)}: {', '.join(voters) or 'none'}")
    check_ballot_depth(engine, dataset, voters, top_k)
    return voters


def check_ballot_depth(engine: Engine, dataset: str, voters: Sequence[str], top_k: int) -> None:
    """Under top-K storage a ballot can be no deeper than the refs stored per query (then it is exact)."""
    short = engine.query(
        "SELECT technique, min(n_stored) AS n_stored FROM score_stats WHERE dataset = $dataset "
        "AND n_stored < least(n_refs, $top_k) GROUP BY technique ORDER BY technique",
        {"dataset": dataset, "top_k": int(top_k)})
    short = short.filter(pl.col("technique").is_in(list(voters)))
    if short.height:
        t, n = short.row(0)
        raise VprError(f"ballot depth --top-k {top_k} is deeper than the {n} references stored per query for "
                       f"technique {t} (ingested with --top-k {n}); vote with --top-k {n} or less, or re-ingest")


def build_profile(engine: Engine, dataset: str, voters: list[str], top_k: int) -> tuple[pl.DataFrame, pl.DataFrame]:
    """Ballots (the profile) and candidate tallies, registered as vote_ballots and vote_candidates."""
    ballots = engine.sql("voting/ballots", dataset=dataset, techniques=voters, top_k=top_k)
    if ballots.is_empty():
        raise VprError(f"dataset {dataset} has no scores for {', '.join(voters)}")
    engine.register(BALLOTS_VIEW, ballots)
    candidates = engine.sql("voting/candidates", top_k=top_k)
    engine.register(CANDIDATES_VIEW, candidates)
    bounded = candidates.filter(~pl.col("confidence_exact"))["query_id"].n_unique()
    if bounded:
        from .metrics import TopKBoundWarning

        warnings.warn(f"dataset {dataset}: top-K storage: summed confidence (score, and ties broken by it) is a "
                      f"lower bound for {bounded} of {candidates['query_id'].n_unique()} queries (a candidate "
                      f"outside a voter's stored refs counts 0.001); ballots, ranks and counts are exact",
                      TopKBoundWarning, stacklevel=2)
    return ballots, candidates


def _winners(frame: pl.DataFrame) -> pl.DataFrame:
    """The common winner frame: query_id, winner_ref_id, summed_confidence, has_condorcet_winner."""
    if "has_condorcet_winner" not in frame.columns:
        frame = frame.with_columns(pl.lit(None, pl.Boolean).alias("has_condorcet_winner"))
    return frame.select(
        pl.col("query_id").cast(pl.Int32), pl.col("winner_ref_id").cast(pl.Int32),
        pl.col("summed_confidence").cast(pl.Float64), pl.col("has_condorcet_winner"),
    ).sort("query_id")


def irv_winners(engine: Engine, ballots: pl.DataFrame) -> pl.DataFrame:
    """Instant runoff for every query: one SQL round over all undecided queries per iteration."""
    standing = ballots.filter(pl.col("rank").is_not_null()).select("voter", "query_id", "ref_id", "rank")
    won = []
    # every round decides a query or eliminates one of its candidates: rounds <= candidates per query
    most = standing.group_by("query_id").agg(pl.col("ref_id").n_unique())["ref_id"].max()
    max_rounds = (most if isinstance(most, int) else 0) + 1
    for _ in range(max_rounds):
        if not standing.height:
            break
        engine.register(IRV_VIEW, standing)
        status = engine.sql("voting/irv_round")
        won.append(status.filter(pl.col("status") == "won").select(
            "query_id", pl.col("ref_id").alias("winner_ref_id"), "summed_confidence"))
        keep = status.filter(pl.col("status") == "continuing").select("query_id", "ref_id")
        standing = standing.join(keep, on=["query_id", "ref_id"], how="semi")
    if standing.height:
        raise VprError(f"instant runoff did not finish within {max_rounds} rounds (an internal error)")
    return _winners(pl.concat(won))


def scheme_winners(engine: Engine, scheme: str, ballots: pl.DataFrame, top_k: int) -> pl.DataFrame:
    """Winners of one unweighted scheme over the registered profile (or weighted, given vote_weights)."""
    if scheme == "irv":
        return irv_winners(engine, ballots)
    if scheme == "weighted_borda":
        return _winners(engine.sql(f"voting/{scheme}", top_k=top_k))
    if scheme in ("plurality", "borda", "condorcet", "contingent", "weighted_plurality"):
        return _winners(engine.sql(f"voting/{scheme}"))
    raise VprError(f"unknown voting scheme {scheme!r}")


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
                   config: VoteConfig = VoteSettings()) -> pl.DataFrame:
    """One row per (scheme, query): query_id, scheme, winner_ref_id, score, correct, has_condorcet_winner.

    Rows follow `schemes`, then query id. `has_condorcet_winner` is null except for condorcet.
    """
    from . import voting_folds

    schemes = parse_schemes(list(schemes))
    voters = check_vote_input(engine, dataset, techniques, config.top_k)
    ballots, _ = build_profile(engine, dataset, voters, config.top_k)
    gt = ground_truth_pairs(engine, dataset)
    plain = [s for s in THESIS_SCHEMES if s in schemes or "adaptive" in schemes]
    done: dict[str, pl.DataFrame] = {}
    for scheme in plain:
        done[scheme] = with_outcome(scheme_winners(engine, scheme, ballots, config.top_k), gt, scheme, len(voters))
    weighted = [s for s in schemes if s.startswith("weighted_")]
    if weighted:
        engine.register(WEIGHTS_VIEW, voting_folds.voter_weights(engine, dataset, voters, config))
        for scheme in weighted:
            done[scheme] = with_outcome(scheme_winners(engine, scheme, ballots, config.top_k), gt, scheme, len(voters))
    if "adaptive" in schemes:
        done["adaptive"] = voting_folds.adaptive_decisions(pl.concat([done[s] for s in THESIS_SCHEMES]), config)
    return pl.concat([done[s] for s in schemes])


def vote_summary(engine: Engine, decisions: pl.DataFrame, *, n_voters: int, top_k: int) -> pl.DataFrame:
    """Per scheme: scheme, n_correct, accuracy, auc_pr, ep, condorcet_winner_share, n_queries,
    n_voters, top_k, accuracy_low, accuracy_high (the accuracy's Wilson 95 % interval; rows in
    the order of first appearance in `decisions`).

    n_correct out of n_queries are the thesis's "performance bounds" (radar charts).
    """
    from .metrics import system_metrics
    from .significance import with_wilson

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
                      voters: Sequence[str] | None = None, config: VoteConfig = VoteSettings()) -> pl.DataFrame:
    """McNemar (docs/methods.md §7) for every pair of schemes once (first = the better) and, given
    the dataset and voters, each scheme against the dataset's best single technique and against
    MPF over the voters (the `min(mpf_size, voters)` with the best training-fold accuracy fused, folds of
    `config`; left out when there are fewer queries than folds); all rows are one Holm family.
    Columns PAIR_COLUMNS of `significance`."""
    from .significance import comparison_family

    schemes = decisions["scheme"].unique(maintain_order=True).to_list()
    long = decisions.select(pl.col("scheme").alias("system"), "query_id", "correct")
    references: list[str] = []
    if dataset is not None:
        from . import fusion
        from .leaderboard import best_technique
        from .voting_folds import query_folds

        best = best_technique(engine, dataset)
        tech = engine.query("SELECT technique AS system, query_id, correct FROM outcomes "
                            "WHERE dataset = $dataset AND technique = $technique",
                            {"dataset": dataset, "technique": best})
        long = pl.concat([long, tech], how="vertical_relaxed")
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
