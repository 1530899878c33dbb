-- name: voting/condorcet
-- description: Condorcet with Copeland fallback (docs/methods.md §6) over vote_ballots and vote_candidates.
-- description: M_ij = voters ranking i above j (a candidate off a ballot ranks below all on it, two
-- description: candidates off it are not ranked against each other). Writing a_i = voters with i on
-- description: their ballot and B_ij = voters with both on it and i above j: M_ij = a_i - B_ji, so the
-- description: margin M_ij - M_ji = a_i - a_j + B_ij - B_ji, and for pairs sharing no ballot it is
-- description: a_i - a_j. Pairwise wins of i = #{j : margin > 0}; the Condorcet winner beats every
-- description: other candidate (wins = candidates - 1). Winner = most pairwise wins (this picks the
-- description: Condorcet winner when there is one) -> highest Borda -> lowest ref id.
-- input: vote_ballots (voter, query_id, ref_id, rank)
-- input: vote_candidates (query_id, ref_id, n_on_ballot, borda_points, summed_confidence)
WITH cand AS (
    SELECT query_id, ref_id, n_on_ballot, borda_points, summed_confidence,
           rank() OVER (PARTITION BY query_id ORDER BY n_on_ballot ASC) - 1 AS n_fewer,
           count(*) OVER (PARTITION BY query_id) AS n_candidates
    FROM vote_candidates
),
on_ballot AS (
    SELECT voter, query_id, ref_id, rank FROM vote_ballots WHERE rank IS NOT NULL
),
shared AS (  -- pairs on a common ballot: B_ij and B_ji
    SELECT a.query_id, a.ref_id AS i, b.ref_id AS j,
           sum(CASE WHEN a.rank < b.rank THEN 1 ELSE 0 END) AS i_above,
           sum(CASE WHEN a.rank > b.rank THEN 1 ELSE 0 END) AS j_above
    FROM on_ballot AS a
    JOIN on_ballot AS b ON a.query_id = b.query_id AND a.voter = b.voter AND a.ref_id <> b.ref_id
    GROUP BY a.query_id, a.ref_id, b.ref_id
),
shared_margin AS (
    SELECT s.query_id, s.i,
           ci.n_on_ballot - cj.n_on_ballot + s.i_above - s.j_above AS margin,
           cj.n_on_ballot < ci.n_on_ballot AS j_fewer
    FROM shared AS s
    JOIN cand AS ci ON s.query_id = ci.query_id AND s.i = ci.ref_id
    JOIN cand AS cj ON s.query_id = cj.query_id AND s.j = cj.ref_id
),
shared_wins AS (
    SELECT query_id, i AS ref_id,
           sum(CASE WHEN margin > 0 THEN 1 ELSE 0 END) AS wins,
           sum(CASE WHEN j_fewer THEN 1 ELSE 0 END) AS fewer
    FROM shared_margin
    GROUP BY query_id, i
),
copeland AS (
    -- wins over pairs sharing no ballot: the j with a_j < a_i, less those that share a ballot
    SELECT c.query_id, c.ref_id, c.borda_points, c.summed_confidence, c.n_candidates,
           c.n_fewer - coalesce(w.fewer, 0) + coalesce(w.wins, 0) AS pairwise_wins
    FROM cand AS c
    LEFT JOIN shared_wins AS w ON c.query_id = w.query_id AND c.ref_id = w.ref_id
),
ordered AS (
    SELECT query_id, ref_id, summed_confidence, pairwise_wins, n_candidates,
           row_number() OVER (PARTITION BY query_id
                              ORDER BY pairwise_wins DESC, borda_points DESC, ref_id ASC) AS place
    FROM copeland
)
SELECT query_id, ref_id AS winner_ref_id, summed_confidence,
       pairwise_wins = n_candidates - 1 AS has_condorcet_winner
FROM ordered
WHERE place = 1
