-- name: metrics/technique_outcomes
-- description: Each given technique of a dataset alone, as a system (docs/methods.md §0): the shape of
-- description: `scored_outcomes` (system, query_id, correct, score), so one set of PR statistics serves
-- description: techniques and ensembles alike, with system = technique, score = its top-1 score s(q),
-- description: match_ref_id = its top-1 match m(q) and cost 1 (one technique run per query).
-- param: dataset     the dataset id
-- param: techniques  list of technique ids
SELECT technique AS system,
       query_id,
       correct,
       CAST(top1_score AS DOUBLE) AS score,
       top1_ref_id AS match_ref_id,
       1 AS cost
FROM outcomes
WHERE dataset = $dataset AND list_contains($techniques, technique)
ORDER BY technique, query_id
