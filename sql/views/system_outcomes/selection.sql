-- name: views/system_outcomes/selection
-- description: Calibrated-selection runs (selection_decisions, docs/methods.md §12): one system per mode and
-- description: ordered combination, select_<mode>:<t1>+<t2>+...; score = the chosen technique's calibrated
-- description: p, cost = techniques_run.
SELECT d.dataset,
       'select_' || d.mode || ':' || d.combination AS system,
       'selection' AS family,
       d.run AS run_id,
       d.query_id,
       d.top1_ref_id AS match_ref_id,
       d.p AS score,
       d.correct,
       d.techniques_run AS cost,
       length(d.combination) - length(replace(d.combination, '+', '')) + 1 AS n_techniques,
       r.created_at
FROM selection_decisions AS d
LEFT JOIN selection_runs AS r ON r.dataset = d.dataset AND r.run = d.run
