-- name: views/system_runs
-- description: One row per stored run of a system (dataset, family, system, run_id) of
-- description: system_outcomes: n_queries, n_correct, accuracy, total_cost (exact integer sum of
-- description: the per-query costs), mean_cost, n_techniques, created_at, and `latest`: true for
-- description: the newest run of each (dataset, family, system) (created_at, then run_id, descending).
WITH runs AS (
    SELECT dataset, family, system, run_id,
           CAST(count(*) AS BIGINT) AS n_queries,
           CAST(count(*) FILTER (WHERE correct) AS BIGINT) AS n_correct,
           CAST(sum(cost) AS BIGINT) AS total_cost,
           max(n_techniques) AS n_techniques,
           max(created_at) AS created_at
    FROM system_outcomes
    GROUP BY dataset, family, system, run_id
)
SELECT dataset, family, system, run_id, n_queries, n_correct,
       CAST(n_correct AS DOUBLE) / n_queries AS accuracy,
       total_cost,
       CAST(total_cost AS DOUBLE) / n_queries AS mean_cost,
       n_techniques, created_at,
       row_number() OVER (PARTITION BY dataset, family, system
                          ORDER BY created_at DESC NULLS LAST, run_id DESC) = 1 AS latest
FROM runs
