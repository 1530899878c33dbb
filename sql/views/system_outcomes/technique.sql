-- name: views/system_outcomes/technique
-- description: Each technique alone (table outcomes): system = run_id = the technique id, its
-- description: top-1 match and score; cost 1.
SELECT o.dataset,
       o.technique AS system,
       'technique' AS family,
       o.technique AS run_id,
       o.query_id,
       o.top1_ref_id AS match_ref_id,
       o.top1_score AS score,
       o.correct,
       1 AS cost,
       1 AS n_techniques,
       d.ingested_at AS created_at
FROM outcomes AS o
LEFT JOIN datasets AS d ON d.dataset = o.dataset
