-- name: confidence/auroc
-- description: AUROC of each system's score as a predictor of correct (docs/methods.md §12): the Mann-Whitney
-- description: statistic (sum of the correct queries' mid-ranks - P (P + 1) / 2) / (P N), P correct and
-- description: N wrong queries, tied scores sharing their mean rank; equal to sklearn.metrics.roc_auc_score.
-- description: NULL when one class is absent.
-- input: scored_outcomes (system, correct, score)  one row per system and query
WITH ranked AS (
    SELECT system, correct,
           rank() OVER (PARTITION BY system ORDER BY score)
           + (count(*) OVER (PARTITION BY system, score) - 1) / 2.0 AS mid_rank
    FROM scored_outcomes
),
sums AS (
    SELECT system,
           CAST(sum(CASE WHEN correct THEN 1 ELSE 0 END) AS DOUBLE) AS n_pos,
           CAST(sum(CASE WHEN correct THEN 0 ELSE 1 END) AS DOUBLE) AS n_neg,
           sum(CASE WHEN correct THEN mid_rank ELSE 0.0 END) AS rank_sum
    FROM ranked
    GROUP BY system
)
SELECT system,
       CASE WHEN n_pos = 0 OR n_neg = 0 THEN NULL
            ELSE (rank_sum - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg)
       END AS auroc
FROM sums
ORDER BY system
