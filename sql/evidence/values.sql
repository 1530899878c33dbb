-- name: evidence/values
-- description: The evidence value of each technique given and every query of a dataset (docs/methods.md §3), before
-- description: calibration: `top1` = the top-1 score s_t(q); `margin` = top-1 minus top-2 score.
-- description: Decision: a null top-2 score (a dataset with a single reference) gives margin 0,
-- description: the same as a tie for first place: the scores do not separate the top match.
-- param: dataset     the dataset id
-- param: techniques  list of technique ids
-- param: evidence    'top1' or 'margin'
SELECT technique,
       query_id,
       top1_ref_id,
       correct,
       CASE WHEN $evidence = 'margin'
            THEN CAST(top1_score AS DOUBLE) - CAST(coalesce(top2_score, top1_score) AS DOUBLE)
            ELSE CAST(top1_score AS DOUBLE)
       END AS value
FROM outcomes
WHERE dataset = $dataset AND list_contains($techniques, technique)
ORDER BY technique, query_id
