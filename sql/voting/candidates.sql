-- name: voting/candidates
-- description: Per query and candidate, over the registered profile vote_ballots (voting/ballots):
-- description: summed_confidence = sum over ALL voters of their confidence for the candidate (SPEC 6
-- description: "sum over all voters"; confidence is the normalised similarity, which every voter has
-- description: for every ref, so a voter whose ballot lacks the candidate still contributes it),
-- description: n_on_ballot = voters ranking it, first_preferences = voters ranking it first,
-- description: borda_points = sum of K - rank over the ballots it is on, best_rank = its best rank,
-- description: n_voters = voters in the profile.
-- param: top_k  ballot depth K used to build vote_ballots
SELECT query_id,
       ref_id,
       sum(CAST(confidence AS DOUBLE)) AS summed_confidence,
       CAST(count(rank) AS INTEGER) AS n_on_ballot,
       CAST(sum(CASE WHEN rank = 0 THEN 1 ELSE 0 END) AS INTEGER) AS first_preferences,
       CAST(sum(CASE WHEN rank IS NOT NULL THEN $top_k - rank ELSE 0 END) AS BIGINT) AS borda_points,
       min(rank) AS best_rank,
       CAST(count(*) AS INTEGER) AS n_voters
FROM vote_ballots
GROUP BY query_id, ref_id
