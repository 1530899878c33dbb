-- name: voting/weighted_plurality
-- description: Weighted plurality (beyond the thesis) over vote_ballots, vote_candidates and
-- description: vote_weights (voter, query_id, weight): a voter's first preference counts its weight
-- description: (the number of training queries it gets right, which orders voters exactly as their
-- description: training accuracy does, all voters of a query sharing one training fold); most weight
-- description: wins; ties -> highest summed confidence -> lowest ref id (as plurality).
-- input: vote_ballots (voter, query_id, ref_id, rank)
-- input: vote_candidates (query_id, ref_id, summed_confidence)
-- input: vote_weights (voter, query_id, weight)
WITH tally AS (
    SELECT b.query_id, b.ref_id, sum(CASE WHEN b.rank = 0 THEN w.weight ELSE 0 END) AS weighted_first
    FROM vote_ballots AS b
    JOIN vote_weights AS w ON b.voter = w.voter AND b.query_id = w.query_id
    GROUP BY b.query_id, b.ref_id
),
ordered AS (
    SELECT c.query_id, c.ref_id, c.summed_confidence,
           row_number() OVER (PARTITION BY c.query_id
                              ORDER BY t.weighted_first DESC, c.summed_confidence DESC, c.ref_id ASC) AS place
    FROM vote_candidates AS c
    JOIN tally AS t ON c.query_id = t.query_id AND c.ref_id = t.ref_id
)
SELECT query_id, ref_id AS winner_ref_id, summed_confidence
FROM ordered
WHERE place = 1
