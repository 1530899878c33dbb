-- name: metrics/pr_curve
-- description: Precision/recall curve per system of the input scored_outcomes (docs/methods.md §1): one point per distinct
-- description: threshold t over the scores, predicted positives = queries with score >= t,
-- description: precision = TP / predicted positives, recall = TP / base, where base = correct queries
-- description: (recall_base 'all') or $n_with_gt (recall_base 'queries'); plus the final point
-- description: (threshold null, recall 0, precision 1), as sklearn.metrics.precision_recall_curve(y, s).
-- description: Rows are in sklearn's order: threshold ascending, the final point last.
-- description: Edge rule: a ratio with a zero (or null) denominator is NULL (NaN in the frame), so a
-- description: system without a correct query under 'all' has recall NULL at every point.
-- param: recall_base  'all' (recall = TP / correct queries) or 'queries' (recall = TP / n_with_gt)
-- param: n_with_gt    number of queries with non-empty GT (read only when recall_base is 'queries')
-- input: scored_outcomes (system, correct, score)  one row per system and query; score larger = more confident
WITH pc_outcomes AS (
    SELECT system, score, CASE WHEN correct THEN 1 ELSE 0 END AS hit FROM scored_outcomes
),
pc_by_score AS (
    SELECT system, score, count(*) AS n_at, sum(hit) AS tp_at FROM pc_outcomes GROUP BY system, score
),
pc_cumulative AS (
    SELECT system,
           score AS threshold,
           sum(n_at) OVER (PARTITION BY system ORDER BY score DESC
                           ROWS BETWEEN UNBOUNDED PRECEDING AND CURRENT ROW) AS n_predicted,
           sum(tp_at) OVER (PARTITION BY system ORDER BY score DESC
                            ROWS BETWEEN UNBOUNDED PRECEDING AND CURRENT ROW) AS n_true_positive
    FROM pc_by_score
),
pc_base AS (
    SELECT system,
           CASE WHEN $recall_base = 'queries' THEN CAST($n_with_gt AS BIGINT) ELSE sum(hit) END AS n_recall_base
    FROM pc_outcomes
    GROUP BY system
),
pc_points AS (
    SELECT system, threshold, n_predicted, n_true_positive FROM pc_cumulative
    UNION ALL
    SELECT system, CAST(NULL AS DOUBLE) AS threshold, 0 AS n_predicted, 0 AS n_true_positive FROM pc_base
)
SELECT p.system,
       p.threshold,
       CAST(p.n_predicted AS BIGINT) AS n_predicted,
       CAST(p.n_true_positive AS BIGINT) AS n_true_positive,
       CASE WHEN p.threshold IS NULL THEN 1.0
            ELSE CAST(p.n_true_positive AS DOUBLE) / NULLIF(p.n_predicted, 0) END AS precision,
       CAST(p.n_true_positive AS DOUBLE) / NULLIF(b.n_recall_base, 0) AS recall
FROM pc_points AS p
JOIN pc_base AS b ON p.system = b.system
ORDER BY p.system, p.threshold ASC NULLS LAST
