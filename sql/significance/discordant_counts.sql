-- name: significance/discordant_counts
-- description: McNemar's counts (docs/methods.md §7), the one place they are taken: for each pair
-- description: (first, second) of comparison_pairs, over the queries both systems answered in
-- description: paired_outcomes: n_first_only = N_sf (first right, second wrong), n_second_only = N_fs
-- description: (the reverse), n_both, n_neither and n_queries. A pair that shares no query has no row.
-- description: Z, the exact p and Holm's correction are taken from these by analytics.significance.
-- input: paired_outcomes (system, query_id, correct)  one row per system and query
-- input: comparison_pairs (first, second)  the pairs to count
WITH dc_pairs AS (
    SELECT DISTINCT first, second FROM comparison_pairs
)
SELECT p.first,
       p.second,
       CAST(count(*) FILTER (WHERE a.correct AND NOT b.correct) AS BIGINT) AS n_first_only,
       CAST(count(*) FILTER (WHERE b.correct AND NOT a.correct) AS BIGINT) AS n_second_only,
       CAST(count(*) FILTER (WHERE a.correct AND b.correct) AS BIGINT) AS n_both,
       CAST(count(*) FILTER (WHERE NOT a.correct AND NOT b.correct) AS BIGINT) AS n_neither,
       CAST(count(*) AS BIGINT) AS n_queries
FROM dc_pairs AS p
JOIN paired_outcomes AS a ON a.system = p.first
JOIN paired_outcomes AS b ON b.system = p.second AND b.query_id = a.query_id
GROUP BY p.first, p.second
ORDER BY p.first, p.second
