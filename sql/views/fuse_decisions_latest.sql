-- name: views/fuse_decisions_latest
-- description: fuse_decisions of the latest `vpr fuse` run of each (dataset, combination of
-- description: techniques) (fuse_runs.created_at, then run, descending).
WITH ranked AS (
    SELECT dataset, run,
           row_number() OVER (PARTITION BY dataset, combination ORDER BY created_at DESC NULLS LAST, run DESC) AS k
    FROM fuse_runs
)
SELECT d.*
FROM fuse_decisions AS d
JOIN ranked AS r ON r.dataset = d.dataset AND r.run = d.run
WHERE r.k = 1
