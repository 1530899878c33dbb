"""`vpr vote`: every scheme's winners, stored with the schemes' PR curves and McNemar pairs."""

from __future__ import annotations

from dataclasses import dataclass, field

import polars as pl

from ..analytics import voting
from ..analytics.significance import mcnemar_pairs
from ..engine import Engine
from ..lake import Lake
from ..results import Result
from ..settings import VoteSettings
from .common import curves_result, notes_of_warnings, pr_curve_rows

FAMILY = "voting"


@dataclass
class VoteRun:
    run: str
    schemes: list[str]
    decisions: pl.DataFrame  # per scheme and query (voting.DECISION_COLUMNS and has_condorcet_winner)
    summary: pl.DataFrame  # per scheme
    notes: list[str] = field(default_factory=list)


def n_queries(engine: Engine, dataset: str) -> int:
    rows = engine.query("SELECT n_queries FROM datasets WHERE dataset = $dataset", {"dataset": dataset})
    return int(rows["n_queries"][0])


def chosen_schemes(engine: Engine, dataset: str, spec: str, folds: int, notes: list[str]) -> list[str]:
    """The schemes `spec` asks for; `all` leaves out the fold-based ones when there are fewer queries than folds."""
    schemes = voting.parse_schemes(spec)
    asked_all = any(p.strip().lower() == "all" for p in spec.split(","))
    if asked_all and n_queries(engine, dataset) < folds:
        notes.append(f"leaving out {', '.join(voting.EXTRA_SCHEMES)}: dataset {dataset} has fewer queries than "
                     f"--folds {folds}")
        schemes = [s for s in schemes if s not in voting.EXTRA_SCHEMES]
    return schemes


def run_vote(engine: Engine, lake: Lake, dataset: str, voters: list[str], spec: str,
             settings: VoteSettings = VoteSettings(), *, wait: bool = True) -> VoteRun:
    """Vote with `voters` under the schemes of `spec` (docs/methods.md §6), stored: vote_summary
    and vote_decisions (the schemes' partitions of the run), each scheme's PR curve, and
    McNemar between every two schemes the run has stored (vote_pairs), in one transaction."""
    settings.validate()
    notes: list[str] = []
    schemes = chosen_schemes(engine, dataset, spec, settings.folds, notes)
    with notes_of_warnings(notes):
        decisions = voting.vote_decisions(engine, dataset, voters, schemes, settings)
        summary = voting.vote_summary(engine, decisions, n_voters=len(voters), top_k=settings.top_k)
    run = voting.run_id(voters, settings)
    extra: list[Result] = []
    outcomes = decisions.select(pl.col("scheme").alias("system"), "query_id", "correct", "score")
    curves = pr_curve_rows(engine, dataset, FAMILY, run, outcomes)
    extra += [curves_result(curves.filter(pl.col("system") == s), dataset, FAMILY, run, s) for s in schemes]
    pairs = scheme_pairs(engine, dataset, run, decisions)
    if pairs is not None:
        extra.append(("vote_pairs", pairs, {"dataset": dataset, "run": run}))
    voting.write_vote(lake, dataset, voters, settings, summary, decisions, wait=wait, extra=extra)
    return VoteRun(run, schemes, decisions, summary, notes)


def scheme_pairs(engine: Engine, dataset: str, run: str, decisions: pl.DataFrame) -> pl.DataFrame | None:
    """McNemar (docs/methods.md §7) between every two schemes of the run, the new `decisions` and
    those stored before for its other schemes: each pair in both orders (first-major, schemes
    by name), one Holm family; None with fewer than two schemes."""
    long = decisions.select(pl.col("scheme").alias("system"), "query_id", "correct")
    stored = engine.query(
        "SELECT scheme AS system, query_id, correct FROM vote_decisions WHERE dataset = $dataset AND run = $run",
        {"dataset": dataset, "run": run})
    new = set(long["system"].to_list())
    long = pl.concat([long, stored.filter(~pl.col("system").is_in(list(new)))], how="vertical_relaxed")
    schemes = sorted(set(long["system"].to_list()))
    if len(schemes) < 2:
        return None
    pairs = mcnemar_pairs(engine, long, schemes, both_orders=True)
    return pairs.with_columns(pl.lit(dataset).alias("dataset"), pl.lit(run).alias("run"))
