"""Universal voting schemes over technique ballots (docs/methods.md §6), set-based for all queries at once.

A package of four modules, importing one way: `schemes` (the scheme names, settings and each
scheme's SQL over a profile; it imports none of the others), `profile` (the ballots and
candidate tallies as pipeline steps), `folds` (voter weights and the adaptive choice from
training folds) and `decisions` (vote_decisions, the summary, significance, lake writes).
"""

from .decisions import (
    DECISION_COLUMNS,
    MPF,
    ground_truth_pairs,
    run_id,
    vote_decisions,
    vote_significance,
    vote_summary,
    with_outcome,
    write_vote,
)
from .folds import adaptive_choices, adaptive_decisions, add_weight_step, query_folds
from .profile import Profile, build_profile, check_ballot_depth, check_vote_input, voters_frame
from .schemes import (
    ALL_SCHEMES,
    DEFAULT_TOP_K,
    EXTRA_SCHEMES,
    THESIS_SCHEMES,
    WINNER_COLUMNS,
    VoteConfig,
    irv_winners,
    parse_schemes,
    scheme_winners,
)

__all__ = [
    "ALL_SCHEMES", "DECISION_COLUMNS", "DEFAULT_TOP_K", "EXTRA_SCHEMES", "MPF", "THESIS_SCHEMES", "WINNER_COLUMNS",
    "Profile", "VoteConfig", "adaptive_choices", "adaptive_decisions", "add_weight_step", "build_profile",
    "check_ballot_depth", "check_vote_input", "ground_truth_pairs", "irv_winners", "parse_schemes", "query_folds",
    "run_id", "scheme_winners", "vote_decisions", "vote_significance", "vote_summary", "voters_frame",
    "with_outcome", "write_vote",
]
