-- name: views/system_outcomes_latest
-- description: system_outcomes restricted to the latest run of each (dataset, family, system):
-- description: one row per (dataset, family, system, query_id), so GROUP BY system counts each
-- description: query once.
SELECT o.*
FROM system_outcomes AS o
JOIN system_runs AS r
  ON r.dataset = o.dataset AND r.family = o.family AND r.system = o.system AND r.run_id = o.run_id
WHERE r.latest
