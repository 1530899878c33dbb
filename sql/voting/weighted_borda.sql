-- name: voting/weighted_borda
-- description: Weighted Borda count (beyond the thesis) over vote_ballots, vote_candidates and
-- description: vote_weights (voter, query_id, weight): rank r on a voter's ballot of depth K earns
-- description: weight x (K - r); most points wins; ties -> best single rank on any ballot -> highest
-- description: summed confidence -> lowest ref id (as the Borda count).
-- param: top_k  ballot depth K used to build vote_ballots
-- input: vote_ballots (voter, query_id, ref_id, rank)
-- input: vote_candidates (query_id, ref_id, summed_confidence, best_rank)
-- input: vote_weights (voter, query_id, weight)
WITH tally AS (
    SELECT b.query_id, b.ref_id,
           sum(CASE WHEN b.rank IS NOT NULL THEN w.weight * ($top_k - b.rank) ELSE 0 END) AS weighted_points
    FROM vote_ballots AS b
    JOIN vote_weights AS w ON b.voter = w.voter AND b.query_id = w.query_id
    GROUP BY b.query_id, b.ref_id
),
ordered AS (
    SELECT c.query_id, c.ref_id, c.summed_confidence,
           row_number() OVER (PARTITION BY c.query_id
                              ORDER BY t.weighted_points DESC, c.best_rank ASC, c.summed_confidence DESC,
                                       c.ref_id ASC) AS place
    FROM vote_candidates AS c
    JOIN tally AS t ON c.query_id = t.query_id AND c.ref_id = t.ref_id
)
SELECT query_id, ref_id AS winner_ref_id, summed_confidence
FROM ordered
WHERE place = 1
