-- name: views/system_outcomes/switchfuse
-- description: The systems of a SwitchFuse run (switchfuse_outcomes) other than the techniques
-- description: alone: switchfuse (family switchfuse), switchhit_<unit> and switchhit_union (family
-- description: switchhit), mpf and fuse_all (family fusion). run_id = the run's settings id.
SELECT o.dataset,
       o.system,
       CASE WHEN o.system = 'switchfuse' THEN 'switchfuse'
            WHEN o.system IN ('mpf', 'fuse_all') THEN 'fusion'
            ELSE 'switchhit' END AS family,
       coalesce(s.run, 'switchfuse') AS run_id,
       o.query_id,
       o.match_ref_id,
       o.score,
       o.correct,
       o.cost,
       s.n_techniques,
       s.created_at
FROM switchfuse_outcomes AS o
JOIN switchfuse_summary AS s ON s.dataset = o.dataset AND s.system = o.system
LEFT JOIN techniques AS t ON t.dataset = o.dataset AND t.technique = o.system
WHERE t.technique IS NULL
