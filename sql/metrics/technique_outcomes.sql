-- name: metrics/technique_outcomes
-- description: The outcomes of the given techniques of a dataset in the shape of `scored_outcomes`
-- description: (system, query_id, correct, score), so one set of PR statistics serves techniques
-- description: and ensembles alike: system = technique, score = top-1 score s(q) (docs/methods.md §0).
-- param: dataset     the dataset id
-- param: techniques  list of technique ids
SELECT technique AS system,
       query_id,
       correct,
       CAST(top1_score AS DOUBLE) AS score
FROM outcomes
WHERE dataset = $dataset AND list_contains($techniques, technique)
ORDER BY technique, query_id
