-- name: metrics/technique_outcomes
-- description: Each given technique alone, as a system (docs/methods.md §0): the shape of `scored_outcomes`
-- description: (system, query_id, correct, score), so one set of PR statistics serves techniques and
-- description: ensembles alike, with system = technique, score = its top-1 score s(q), match_ref_id = its
-- description: top-1 match m(q) and cost 1 (one technique run per query). Reads the outcomes as a step
-- description: (outcomes/stored, or outcomes/outcomes recomputed from the scores).
-- param: techniques  list of technique ids
-- input: technique_results (technique, query_id, top1_ref_id, top1_score, correct)  the outcomes
SELECT technique AS system,
       query_id,
       correct,
       CAST(top1_score AS DOUBLE) AS score,
       top1_ref_id AS match_ref_id,
       1 AS cost
FROM technique_results
WHERE list_contains($techniques, technique)
ORDER BY technique, query_id
