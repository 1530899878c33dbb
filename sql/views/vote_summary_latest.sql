-- name: views/vote_summary_latest
-- description: vote_summary restricted to the latest run of each (dataset, scheme) (created_at,
-- description: then run, descending): one row per dataset and scheme.
WITH ranked AS (
    SELECT dataset, run, scheme,
           row_number() OVER (PARTITION BY dataset, scheme ORDER BY created_at DESC NULLS LAST, run DESC) AS k
    FROM vote_summary
)
SELECT s.*
FROM vote_summary AS s
JOIN ranked AS r ON r.dataset = s.dataset AND r.run = s.run AND r.scheme = s.scheme
WHERE r.k = 1
