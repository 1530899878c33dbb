-- name: voting/candidates
-- description: Per query and candidate, over the profile vote_ballots (voting/profile):
-- description: summed_confidence = sum over ALL voters of their confidence for the candidate (docs/methods.md §6
-- description: "sum over all voters"; confidence is the normalised similarity, which every voter has
-- description: for every ref, so a voter whose ballot lacks the candidate still contributes it),
-- description: n_on_ballot = voters ranking it, first_preferences = voters ranking it first,
-- description: borda_points = sum of K - rank over the ballots it is on, best_rank = its best rank,
-- description: n_voters = voters in the profile. Top-K storage: a voter that did not store the
-- description: candidate has no profile row; it counts with the lower bound of its confidence, eps
-- description: (as float32, like every stored confidence), and confidence_exact is false: then
-- description: summed_confidence is a lower bound (at most the voter's K-th confidence higher).
-- param: top_k  ballot depth K used to build vote_ballots
-- param: eps    the floor of the normalised similarity (docs/methods.md §5: 0.001), as fusion/normalised's
-- input: vote_ballots (voter, query_id, ref_id, rank, confidence)  voting/profile
WITH vc_voters AS (
    SELECT count(DISTINCT voter) AS n_voters FROM vote_ballots
)
SELECT b.query_id,
       b.ref_id,
       sum(CAST(b.confidence AS DOUBLE))
           + (v.n_voters - count(*)) * CAST(CAST($eps AS FLOAT) AS DOUBLE) AS summed_confidence,
       CAST(count(b.rank) AS INTEGER) AS n_on_ballot,
       CAST(sum(CASE WHEN b.rank = 0 THEN 1 ELSE 0 END) AS INTEGER) AS first_preferences,
       CAST(sum(CASE WHEN b.rank IS NOT NULL THEN $top_k - b.rank ELSE 0 END) AS BIGINT) AS borda_points,
       min(b.rank) AS best_rank,
       CAST(v.n_voters AS INTEGER) AS n_voters,
       count(*) = v.n_voters AS confidence_exact
FROM vote_ballots AS b CROSS JOIN vc_voters AS v
GROUP BY b.query_id, b.ref_id, v.n_voters
