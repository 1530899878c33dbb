-- name: metrics/pr_summary
-- description: Scalar PR metrics per system (docs/methods.md §1), from the inputs scored_outcomes and
-- description: system_pr_curve (the rows of metrics/pr_curve over the same scored_outcomes):
-- description: accuracy = correct / queries; AUC-PR = trapezoids between consecutive curve points in
-- description: threshold order (= sklearn.metrics.auc(recall, precision)); PR0 = precision at the highest
-- description: threshold; RP100 = 0 if PR0 < 1, else the largest recall among real points (not the final
-- description: one) with precision exactly 1; EP = (PR0 + RP100) / 2; F1max = max over all points of
-- description: 2PR / (P + R). Edge rule: a zero denominator gives NULL (NaN in the frame); a point with
-- description: P + R = 0 has no F1 and is skipped by the max; undefined recall makes AUC-PR and F1max NULL.
-- description: The trapezoids are summed exactly, so independent of the order threads add them
-- description: (docs/methods.md §1): each area (<= 1) is rounded to a multiple of 2^-60, summed as DECIMAL.
-- input: scored_outcomes (system, correct)
-- input: system_pr_curve (system, threshold, n_predicted, n_true_positive, precision, recall)
WITH ps_counts AS (
    SELECT system,
           count(*) AS n_queries,
           CAST(sum(CASE WHEN correct THEN 1 ELSE 0 END) AS BIGINT) AS n_correct
    FROM scored_outcomes
    GROUP BY system
),
ps_ordered AS (
    -- point_order 1 is the final point (threshold null), 2 the highest real threshold, ...
    SELECT system, threshold, n_predicted, n_true_positive, precision, recall,
           row_number() OVER (PARTITION BY system ORDER BY threshold DESC NULLS FIRST) AS point_order,
           lag(precision) OVER (PARTITION BY system ORDER BY threshold DESC NULLS FIRST) AS prev_precision,
           lag(recall) OVER (PARTITION BY system ORDER BY threshold DESC NULLS FIRST) AS prev_recall
    FROM system_pr_curve
),
ps_curve AS (
    SELECT system,
           CAST(sum(CASE WHEN point_order > 1
                         THEN CAST(round((recall - prev_recall) * (precision + prev_precision) / 2
                                         * 1152921504606846976.0) AS DECIMAL(38, 0)) END) AS DOUBLE)
               / 1152921504606846976.0 AS auc_pr,
           max(CASE WHEN point_order = 2 THEN precision END) AS pr0,
           max(CASE WHEN threshold IS NOT NULL AND n_true_positive = n_predicted THEN recall END) AS recall_at_precision_1,
           max(2 * precision * recall / NULLIF(precision + recall, 0)) AS f1_max
    FROM ps_ordered
    GROUP BY system
),
ps_rp100 AS (
    SELECT system, auc_pr, pr0, f1_max,
           CASE WHEN pr0 IS NULL THEN NULL
                WHEN pr0 < 1 THEN 0.0
                ELSE recall_at_precision_1 END AS rp100
    FROM ps_curve
)
SELECT c.system,
       c.n_queries,
       c.n_correct,
       CAST(c.n_correct AS DOUBLE) / NULLIF(c.n_queries, 0) AS accuracy,
       r.auc_pr,
       r.pr0,
       r.rp100,
       (r.pr0 + r.rp100) / 2 AS ep,
       r.f1_max
FROM ps_counts AS c
LEFT JOIN ps_rp100 AS r ON c.system = r.system
ORDER BY c.system
