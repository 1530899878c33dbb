-- name: views/system_outcomes
-- description: Every system's per-query outcome on every dataset, one row per (dataset, family,
-- description: system, run_id, query_id): each technique alone, and each stored run of SwitchHit,
-- description: SwitchFuse and its baselines, fusion and every voting scheme (docs/methods.md §14).
-- description: match_ref_id is the system's answer, score the one its PR curve uses, cost the
-- description: techniques whose scores it needed for the query. A result table keeps every run:
-- description: filter on run_id, or read system_outcomes_latest, so that nothing is counted twice.
-- description: `parts` is the UNION ALL of the files under views/system_outcomes/, one per source of
-- description: systems, each selecting the columns listed here: adding a family is adding a file.
-- parts: dataset, system, family, run_id, query_id, match_ref_id, score, correct, cost, n_techniques, created_at
SELECT CAST(dataset AS VARCHAR) AS dataset,
       CAST(system AS VARCHAR) AS system,
       CAST(family AS VARCHAR) AS family,
       CAST(run_id AS VARCHAR) AS run_id,
       CAST(query_id AS INTEGER) AS query_id,
       CAST(match_ref_id AS INTEGER) AS match_ref_id,
       CAST(score AS DOUBLE) AS score,
       CAST(correct AS BOOLEAN) AS correct,
       CAST(cost AS INTEGER) AS cost,
       CAST(n_techniques AS INTEGER) AS n_techniques,
       CAST(created_at AS TIMESTAMPTZ) AS created_at
FROM parts
