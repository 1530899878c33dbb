-- name: views/system_outcomes/fusion
-- description: Runs of `vpr fuse` (fuse_decisions): one system fuse:<t1>+<t2>+... per run; score
-- description: = the fused score, cost = the number of techniques fused.
SELECT d.dataset,
       'fuse:' || r.combination AS system,
       'fusion' AS family,
       d.run AS run_id,
       d.query_id,
       d.fused_ref_id AS match_ref_id,
       d.fused_score AS score,
       d.correct,
       d.n_fused AS cost,
       d.n_fused AS n_techniques,
       r.created_at
FROM fuse_decisions AS d
JOIN fuse_runs AS r ON r.dataset = d.dataset AND r.run = d.run
