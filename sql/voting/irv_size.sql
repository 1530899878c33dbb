-- name: voting/irv_size
-- description: Instant runoff (docs/methods.md §6): the most candidates any query has on its ballots
-- description: (vote_irv), which bounds the rounds: each round decides a query or eliminates a candidate.
-- input: vote_irv (query_id, ref_id)  the ballot entries (voting/irv_entries)
SELECT CAST(max(n) AS BIGINT) AS n_candidates
FROM (SELECT query_id, count(DISTINCT ref_id) AS n FROM vote_irv GROUP BY query_id) AS per_query
