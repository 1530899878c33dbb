-- name: voting/borda
-- description: Borda count (docs/methods.md §6) per query over vote_candidates: rank r on a ballot of depth K earns
-- description: K - r points; most points wins; ties -> best single rank on any ballot -> highest summed
-- description: confidence -> lowest ref id.
-- input: vote_candidates (query_id, ref_id, summed_confidence, borda_points, best_rank)
WITH ordered AS (
    SELECT query_id, ref_id, summed_confidence,
           row_number() OVER (PARTITION BY query_id
                              ORDER BY borda_points DESC, best_rank ASC, summed_confidence DESC, ref_id ASC) AS place
    FROM vote_candidates
)
SELECT query_id, ref_id AS winner_ref_id, summed_confidence
FROM ordered
WHERE place = 1
