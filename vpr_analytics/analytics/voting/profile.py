"""The voting profile of docs/methods.md §6 as pipeline steps: ballots, confidences, candidate tallies.

`build_profile` opens a pipeline with the steps vote_voters (the voters, a frame), vote_cut
(voting/ballot_cut), vote_entries (voting/ballots), vote_confidence (fusion/normalised: the
one normalisation, shared with fusion), vote_ballots (voting/profile) and vote_candidates
(voting/candidates), the last two kept in temporary tables for the schemes to read.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from functools import cached_property

import polars as pl

from ...engine import Engine
from ...errors import VprError
from ..catalog import dataset_techniques
from ..fusion import EPS, check_eps
from .schemes import BALLOTS, CANDIDATES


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


def voters_frame(voters: Sequence[str]) -> pl.DataFrame:
    """(voter, technique): voter = the 1-based position of the technique among the voters."""
    return pl.DataFrame({"voter": list(range(1, len(voters) + 1)), "technique": list(voters)},
                        schema={"voter": pl.Int32, "technique": pl.String})


class Profile:
    """A dataset's voting profile in a pipeline (`pipeline`, steps vote_ballots and
    vote_candidates); `ballots` and `candidates` fetch them. Close it (or use `with`)."""

    def __init__(self, engine: Engine, dataset: str, voters: list[str], top_k: int, eps: float = EPS):
        self.dataset, self.voters, self.top_k = dataset, list(voters), int(top_k)
        self.pipeline = p = engine.pipeline("vote")
        p.frame("vote_voters", voters_frame(voters))
        p.step("vote_cut", "voting/ballot_cut", dataset=dataset, top_k=self.top_k)
        p.step("vote_entries", "voting/ballots", dataset=dataset, top_k=self.top_k)
        p.step("vote_confidence", "fusion/normalised", inputs={"normalise_values": "vote_entries"},
               eps=check_eps(eps))
        p.step(BALLOTS, "voting/profile", materialise=True)
        p.step(CANDIDATES, "voting/candidates", top_k=self.top_k, eps=eps, materialise=True)

    @cached_property
    def ballots(self) -> pl.DataFrame:
        """voter, technique, query_id, ref_id, rank, similarity, confidence (voting/profile)."""
        return self.pipeline.fetch_one(BALLOTS)

    @cached_property
    def candidates(self) -> pl.DataFrame:
        """The per-candidate tallies of voting/candidates."""
        return self.pipeline.fetch_one(CANDIDATES)

    def close(self) -> None:
        self.pipeline.close()

    def __enter__(self) -> Profile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def build_profile(engine: Engine, dataset: str, voters: list[str], top_k: int, *, eps: float = EPS) -> Profile:
    """The profile of `voters` on `dataset` with ballot depth `top_k` (a TopKBoundWarning when a
    summed confidence is a lower bound, under top-K storage)."""
    profile = Profile(engine, dataset, voters, top_k, eps)
    candidates = profile.candidates
    if candidates.is_empty():
        profile.close()
        raise VprError(f"dataset {dataset} has no scores for {', '.join(voters)}")
    bounded = candidates.filter(~pl.col("confidence_exact"))["query_id"].n_unique()
    if bounded:
        from ..metrics import TopKBoundWarning

        warnings.warn(f"dataset {dataset}: top-K storage: summed confidence (score, and ties broken by it) is a "
                      f"lower bound for {bounded} of {candidates['query_id'].n_unique()} queries (a candidate "
                      f"outside a voter's stored refs counts {eps:g}); ballots, ranks and counts are exact",
                      TopKBoundWarning, stacklevel=2)
    return profile


