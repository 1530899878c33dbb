-- name: views/system_outcomes/switchhit
-- description: SwitchHit runs (switchhit_decisions): one system per ordered combination,
-- description: switchhit:<primary>+<...>; score = the chosen technique's posterior, cost =
-- description: techniques_run.
SELECT d.dataset,
       'switchhit:' || d.combination AS system,
       'switchhit' AS family,
       d.run AS run_id,
       d.query_id,
       d.top1_ref_id AS match_ref_id,
       d.posterior AS score,
       d.correct,
       d.techniques_run AS cost,
       length(d.combination) - length(replace(d.combination, '+', '')) + 1 AS n_techniques,
       r.created_at
FROM switchhit_decisions AS d
LEFT JOIN switchhit_runs AS r ON r.dataset = d.dataset AND r.run = d.run
