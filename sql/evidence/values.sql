-- name: evidence/values
-- description: The confidence estimator of each technique given and every query of a dataset (docs/methods.md §3, §12),
-- description: before calibration, from the outcomes (s1 = top-1, s2 = top-2 score) and score_stats (lo = min,
-- description: mu = mean, sd = population standard deviation of the full vector over all references):
-- description: `top1` = s1; `margin` = s1 - s2; `ratio` = 1 - (s2 - lo) / (s1 - lo), 0 when s1 = lo;
-- description: `zscore` = (s1 - mu) / sd, 0 when sd = 0.
-- description: Decision: a null top-2 score (a dataset with a single reference) counts as s2 = s1, the same as a
-- description: tie for first place (margin 0, ratio 0): the scores do not separate the top match.
-- description: A lake ingested before score_stats kept mu and sd gives NULL zscores (the caller refuses them).
-- param: dataset     the dataset id
-- param: techniques  list of technique ids
-- param: evidence    'top1', 'margin', 'ratio' or 'zscore'
WITH s AS (
    SELECT o.technique, o.query_id, o.top1_ref_id, o.correct,
           CAST(o.top1_score AS DOUBLE) AS s1,
           CAST(coalesce(o.top2_score, o.top1_score) AS DOUBLE) AS s2,
           CAST(st.min_similarity AS DOUBLE) AS lo,
           st.mean_similarity AS mu,
           st.sd_similarity AS sd
    FROM outcomes AS o
    LEFT JOIN score_stats AS st
           ON st.dataset = o.dataset AND st.technique = o.technique AND st.query_id = o.query_id
    WHERE o.dataset = $dataset AND list_contains($techniques, o.technique)
)
SELECT technique,
       query_id,
       top1_ref_id,
       correct,
       CASE WHEN $evidence = 'margin' THEN s1 - s2
            WHEN $evidence = 'ratio' THEN CASE WHEN s1 = lo THEN 0.0 ELSE 1.0 - (s2 - lo) / (s1 - lo) END
            WHEN $evidence = 'zscore' THEN CASE WHEN sd = 0.0 THEN 0.0 ELSE (s1 - mu) / sd END
            ELSE s1
       END AS value
FROM s
ORDER BY technique, query_id
