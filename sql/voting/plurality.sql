-- name: voting/plurality
-- description: Plurality (docs/methods.md §6) per query over vote_candidates: most first preferences; ties ->
-- description: highest summed confidence -> lowest ref id.
-- input: vote_candidates (query_id, ref_id, summed_confidence, first_preferences)
WITH ordered AS (
    SELECT query_id, ref_id, summed_confidence,
           row_number() OVER (PARTITION BY query_id
                              ORDER BY first_preferences DESC, summed_confidence DESC, ref_id ASC) AS place
    FROM vote_candidates
)
SELECT query_id, ref_id AS winner_ref_id, summed_confidence
FROM ordered
WHERE place = 1
