-- name: views/system_outcomes/voting
-- description: Voting runs (vote_decisions): system = the scheme, run_id = the voter set and
-- description: settings; score = the winner's summed confidence / voters, cost = the voters.
SELECT d.dataset,
       d.scheme AS system,
       'voting' AS family,
       d.run AS run_id,
       d.query_id,
       d.winner_ref_id AS match_ref_id,
       d.score,
       d.correct,
       s.n_voters AS cost,
       s.n_voters AS n_techniques,
       s.created_at
FROM vote_decisions AS d
JOIN vote_summary AS s ON s.dataset = d.dataset AND s.run = d.run AND s.scheme = d.scheme
