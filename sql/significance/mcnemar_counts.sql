-- name: significance/mcnemar_counts
-- description: Discordant counts of every ordered pair of distinct systems (docs/methods.md §7) over
-- description: the registered view paired_outcomes (system, query_id, correct), on the queries both
-- description: systems answered: n_first_only = N_sf (first right, second wrong), n_second_only =
-- description: N_fs (the reverse), plus the concordant counts and n_queries for reference.
WITH o AS (
    SELECT system, query_id, correct FROM paired_outcomes
)
SELECT a.system AS first,
       b.system AS second,
       CAST(count(*) FILTER (WHERE a.correct AND NOT b.correct) AS BIGINT) AS n_first_only,
       CAST(count(*) FILTER (WHERE b.correct AND NOT a.correct) AS BIGINT) AS n_second_only,
       CAST(count(*) FILTER (WHERE a.correct AND b.correct) AS BIGINT) AS n_both,
       CAST(count(*) FILTER (WHERE NOT a.correct AND NOT b.correct) AS BIGINT) AS n_neither,
       CAST(count(*) AS BIGINT) AS n_queries
FROM o AS a
JOIN o AS b ON a.query_id = b.query_id AND a.system <> b.system
GROUP BY a.system, b.system
ORDER BY a.system, b.system
