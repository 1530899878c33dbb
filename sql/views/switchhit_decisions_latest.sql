-- name: views/switchhit_decisions_latest
-- description: switchhit_decisions of the latest run of each (dataset, combination) (the run's
-- description: created_at in switchhit_runs, then run, descending): one row per dataset,
-- description: combination and query.
WITH runs AS (
    SELECT DISTINCT d.dataset, d.combination, d.run, r.created_at
    FROM switchhit_decisions AS d
    LEFT JOIN switchhit_runs AS r ON r.dataset = d.dataset AND r.run = d.run
),
ranked AS (
    SELECT dataset, combination, run,
           row_number() OVER (PARTITION BY dataset, combination ORDER BY created_at DESC NULLS LAST, run DESC) AS k
    FROM runs
)
SELECT d.*
FROM switchhit_decisions AS d
JOIN ranked AS r ON r.dataset = d.dataset AND r.combination = d.combination AND r.run = d.run
WHERE r.k = 1
