-- name: voting/irv_entries
-- description: Instant runoff (docs/methods.md §6) before its first round: every ballot entry of the
-- description: profile (a candidate on the voter's top-K ballot, rank not null).
-- input: vote_ballots (voter, query_id, ref_id, rank)  voting/profile
SELECT voter, query_id, ref_id, rank FROM vote_ballots WHERE rank IS NOT NULL
