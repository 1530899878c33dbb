-- name: voting/contingent
-- description: Contingent vote (docs/methods.md §6) over vote_ballots and vote_candidates: a candidate with more
-- description: than half of the first preferences wins; otherwise the two with the most first
-- description: preferences (ties -> higher summed confidence -> lower ref id) go to a runoff, each
-- description: ballot counting for whichever of the two it ranks higher (a ballot ranking neither is
-- description: exhausted); more ballots wins, ties -> higher summed confidence -> lower ref id.
-- input: vote_ballots (voter, query_id, ref_id, rank)
-- input: vote_candidates (query_id, ref_id, first_preferences, summed_confidence, n_voters)
WITH ordered AS (
    SELECT query_id, ref_id, first_preferences, summed_confidence, n_voters,
           row_number() OVER (PARTITION BY query_id
                              ORDER BY first_preferences DESC, summed_confidence DESC, ref_id ASC) AS place
    FROM vote_candidates
),
finalists AS (
    SELECT query_id, ref_id, summed_confidence FROM ordered WHERE place <= 2
),
majority AS (
    SELECT query_id, ref_id, summed_confidence FROM ordered WHERE place = 1 AND 2 * first_preferences > n_voters
),
preferred AS (  -- the better-ranked finalist of each ballot that ranks one
    SELECT b.voter, b.query_id, min(b.rank) AS rank
    FROM vote_ballots AS b
    JOIN finalists AS f ON b.query_id = f.query_id AND b.ref_id = f.ref_id
    WHERE b.rank IS NOT NULL
    GROUP BY b.voter, b.query_id
),
runoff AS (
    SELECT f.query_id, f.ref_id, f.summed_confidence, count(p.voter) AS ballots
    FROM finalists AS f
    LEFT JOIN vote_ballots AS b ON f.query_id = b.query_id AND f.ref_id = b.ref_id
    LEFT JOIN preferred AS p ON b.voter = p.voter AND b.query_id = p.query_id AND b.rank = p.rank
    GROUP BY f.query_id, f.ref_id, f.summed_confidence
),
runoff_ordered AS (
    SELECT query_id, ref_id, summed_confidence,
           row_number() OVER (PARTITION BY query_id
                              ORDER BY ballots DESC, summed_confidence DESC, ref_id ASC) AS place
    FROM runoff
)
SELECT r.query_id,
       coalesce(m.ref_id, r.ref_id) AS winner_ref_id,
       coalesce(m.summed_confidence, r.summed_confidence) AS summed_confidence
FROM runoff_ordered AS r
LEFT JOIN majority AS m ON r.query_id = m.query_id
WHERE r.place = 1
