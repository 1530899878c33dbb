"""The voting schemes of docs/methods.md §6, each one SQL statement over a voting profile.

The profile lives in a pipeline (vpr_analytics/sqlpipeline.py) as the steps `vote_ballots`
(voting/profile: each voter's ballot entries and confidences) and `vote_candidates`
(voting/candidates: the per-candidate tallies), and, for the weighted schemes, `vote_weights`;
each scheme is a step over them, instant runoff one step per round for every undecided query
at once. This module imports nothing of its sibling modules: they import it.
"""

from __future__ import annotations

from collections.abc import Sequence

import polars as pl

from ...errors import VprError
from ...settings.analyses import VoteSettings
from ...sqlpipeline import Pipeline

THESIS_SCHEMES = ("plurality", "borda", "condorcet", "contingent", "irv")
EXTRA_SCHEMES = ("weighted_plurality", "weighted_borda", "adaptive")
ALL_SCHEMES = THESIS_SCHEMES + EXTRA_SCHEMES
VoteConfig = VoteSettings  # ballot depth and folds (docs/methods.md §6), declared in vpr_analytics/settings/
DEFAULT_TOP_K = VoteSettings.top_k
WINNER_COLUMNS = ["query_id", "winner_ref_id", "summed_confidence", "has_condorcet_winner"]
BALLOTS, CANDIDATES, WEIGHTS = "vote_ballots", "vote_candidates", "vote_weights"  # the profile's step names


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


def _winners(frame: pl.DataFrame) -> pl.DataFrame:
    """The common winner frame: query_id, winner_ref_id, summed_confidence, has_condorcet_winner."""
    if "has_condorcet_winner" not in frame.columns:
        frame = frame.with_columns(pl.lit(None, pl.Boolean).alias("has_condorcet_winner"))
    return frame.select(
        pl.col("query_id").cast(pl.Int32), pl.col("winner_ref_id").cast(pl.Int32),
        pl.col("summed_confidence").cast(pl.Float64), pl.col("has_condorcet_winner"),
    ).sort("query_id")


def irv_winners(p: Pipeline) -> pl.DataFrame:
    """Instant runoff for every query of the profile in `p`: one SQL round over all undecided
    queries per iteration (voting/irv_round), the standing entries kept in SQL (voting/irv_standing)."""
    base = p.fresh("irv")
    standing = p.step(f"{base}_standing_0", "voting/irv_entries", materialise=True)
    most = p.fetch_one(p.step(f"{base}_size", "voting/irv_size", inputs={"vote_irv": standing}))
    # every round decides a query or eliminates one of its candidates: rounds <= candidates per query
    max_rounds = int(most["n_candidates"][0] or 0) + 1
    won = []
    for i in range(max_rounds):
        status = p.step(f"{base}_round_{i}", "voting/irv_round", inputs={"vote_irv": standing}, materialise=True)
        rows = p.fetch_one(status)
        won.append(rows.filter(pl.col("status") == "won").select(
            "query_id", pl.col("ref_id").alias("winner_ref_id"), "summed_confidence"))
        if not (rows["status"] == "continuing").any():
            return _winners(pl.concat(won))
        standing = p.step(f"{base}_standing_{i + 1}", "voting/irv_standing",
                          inputs={"vote_irv": standing, "irv_status": status}, materialise=True)
    raise VprError(f"instant runoff did not finish within {max_rounds} rounds (an internal error)")


def scheme_winners(p: Pipeline, scheme: str, top_k: int) -> pl.DataFrame:
    """Winners of one scheme over the profile in `p` (the weighted ones need its vote_weights step)."""
    if scheme == "irv":
        return irv_winners(p)
    if scheme == "weighted_borda":
        return _winners(p.fetch_one(p.step(p.fresh(f"scheme_{scheme}"), f"voting/{scheme}", top_k=int(top_k))))
    if scheme in ("plurality", "borda", "condorcet", "contingent", "weighted_plurality"):
        return _winners(p.fetch_one(p.step(p.fresh(f"scheme_{scheme}"), f"voting/{scheme}")))
    raise VprError(f"unknown voting scheme {scheme!r}")
