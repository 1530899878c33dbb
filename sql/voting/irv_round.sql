-- name: voting/irv_round
-- description: One round of instant runoff (docs/methods.md §6) for every undecided query at once, over
-- description: vote_irv (voter, query_id, ref_id, rank: the ballot entries of the candidates still
-- description: standing) and vote_candidates (Borda points of the full ballots, summed confidence).
-- description: Each ballot counts for its best-ranked standing candidate; a ballot with none is
-- description: exhausted. If the leader (most votes; ties -> highest Borda -> highest summed
-- description: confidence -> lowest ref id) holds more than half of the non-exhausted ballots it is
-- description: 'won'; otherwise the candidate with the fewest votes (ties -> lowest Borda -> lowest
-- description: summed confidence -> highest ref id) is 'eliminated' and the rest are 'continuing'.
-- description: Standing candidates with no vote are not returned: they would be eliminated one by
-- description: one before any candidate holding a vote, each such round transferring no ballot, so
-- description: dropping them together is the same count.
-- input: vote_irv (voter, query_id, ref_id, rank)
-- input: vote_candidates (query_id, ref_id, summed_confidence, borda_points)
WITH top AS (
    SELECT voter, query_id, min(rank) AS rank FROM vote_irv GROUP BY voter, query_id
),
tally AS (
    SELECT b.query_id, b.ref_id, count(*) AS votes
    FROM vote_irv AS b
    JOIN top AS t ON b.voter = t.voter AND b.query_id = t.query_id AND b.rank = t.rank
    GROUP BY b.query_id, b.ref_id
),
active AS (
    SELECT query_id, count(*) AS n_active FROM top GROUP BY query_id
),
keyed AS (
    SELECT t.query_id, t.ref_id, t.votes, a.n_active, c.summed_confidence,
           row_number() OVER (PARTITION BY t.query_id
                              ORDER BY t.votes DESC, c.borda_points DESC, c.summed_confidence DESC,
                                       t.ref_id ASC) AS best_place,
           row_number() OVER (PARTITION BY t.query_id
                              ORDER BY t.votes ASC, c.borda_points ASC, c.summed_confidence ASC,
                                       t.ref_id DESC) AS worst_place
    FROM tally AS t
    JOIN active AS a ON t.query_id = a.query_id
    JOIN vote_candidates AS c ON t.query_id = c.query_id AND t.ref_id = c.ref_id
),
decided AS (
    SELECT query_id FROM keyed WHERE best_place = 1 AND 2 * votes > n_active
)
SELECT k.query_id,
       k.ref_id,
       k.summed_confidence,
       CASE WHEN d.query_id IS NOT NULL THEN (CASE WHEN k.best_place = 1 THEN 'won' ELSE 'lost' END)
            WHEN k.worst_place = 1 THEN 'eliminated'
            ELSE 'continuing' END AS status
FROM keyed AS k
LEFT JOIN decided AS d ON k.query_id = d.query_id
