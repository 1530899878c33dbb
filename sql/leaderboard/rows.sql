-- name: leaderboard/rows
-- description: One row per stored run of every system of a dataset (views system_runs and
-- description: system_outcomes, docs/methods.md §14): n_queries, n_correct, accuracy, mean cost
-- description: (techniques run per query), and the discordant counts against the reference
-- description: technique on the queries both answered: n_sf = system right and reference wrong,
-- description: n_fs the reverse. Sorted by accuracy desc, cost asc, system, family, run_id.
-- param: dataset      the dataset id
-- param: reference    the reference technique (the best single technique)
-- param: latest_only  true: only the latest run of each system (system_runs.latest)
WITH runs AS (
    SELECT family, system, run_id, n_queries, n_correct, accuracy, mean_cost, n_techniques, created_at
    FROM system_runs
    WHERE dataset = $dataset AND (latest OR NOT $latest_only)
),
ref AS (
    SELECT query_id, correct
    FROM system_outcomes
    WHERE dataset = $dataset AND family = 'technique' AND system = $reference
),
paired AS (
    SELECT o.family, o.system, o.run_id,
           CAST(count(*) FILTER (WHERE o.correct AND NOT r.correct) AS BIGINT) AS n_sf,
           CAST(count(*) FILTER (WHERE r.correct AND NOT o.correct) AS BIGINT) AS n_fs,
           CAST(count(*) AS BIGINT) AS n_paired
    FROM system_outcomes AS o
    JOIN ref AS r ON r.query_id = o.query_id
    WHERE o.dataset = $dataset
    GROUP BY o.family, o.system, o.run_id
)
SELECT runs.system, runs.family, runs.run_id, runs.n_queries, runs.n_correct, runs.accuracy,
       runs.mean_cost AS cost, runs.n_techniques, runs.created_at,
       coalesce(p.n_sf, 0) AS n_sf, coalesce(p.n_fs, 0) AS n_fs, coalesce(p.n_paired, 0) AS n_paired
FROM runs
LEFT JOIN paired AS p ON p.family = runs.family AND p.system = runs.system AND p.run_id = runs.run_id
ORDER BY runs.accuracy DESC, runs.mean_cost ASC, runs.system, runs.family, runs.run_id
