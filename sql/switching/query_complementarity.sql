-- name: switching/query_complementarity
-- description: Query-level complementarity of docs/methods.md §4 for every query and ordered pair (A, B) of
-- description: distinct techniques: numerator P(z_A|M_A) P(z_B|M_B) and denominator
-- description: P(z_A|~M_A) P(z_B|~M_B) at the query's bins. A technique without evidence (NULL
-- description: likelihoods: an empty bin under `thesis`) contributes a ratio of 1 (factors 1 and 1).
-- description: The ratio itself, with x/0 = +inf and 0/0 = 1, is taken by evidence.safe_ratio.
-- input: switching_query_evidence (technique, query_id, likelihood_match, likelihood_mismatch)  evidence/query_evidence
WITH e AS (
    SELECT technique, query_id,
           coalesce(likelihood_match, 1.0) AS lm,
           coalesce(likelihood_mismatch, 1.0) AS lmm
    FROM switching_query_evidence
)
SELECT a.query_id,
       a.technique AS reference,
       b.technique,
       a.lm * b.lm AS numerator,
       a.lmm * b.lmm AS denominator
FROM e AS a
JOIN e AS b ON a.query_id = b.query_id AND a.technique <> b.technique
ORDER BY a.query_id, a.technique, b.technique
