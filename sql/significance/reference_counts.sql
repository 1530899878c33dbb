-- name: significance/reference_counts
-- description: Discordant counts of every system against one reference system (docs/methods.md §7)
-- description: over the registered view paired_outcomes (system, query_id, correct), on the queries
-- description: both answered: first = the system, second = the reference, n_first_only = N_sf
-- description: (system right, reference wrong), n_second_only = N_fs (the reverse), n_queries.
-- param: reference  the reference system's name
WITH ref AS (
    SELECT query_id, correct FROM paired_outcomes WHERE system = $reference
)
SELECT o.system AS first,
       $reference AS second,
       CAST(count(*) FILTER (WHERE o.correct AND NOT r.correct) AS BIGINT) AS n_first_only,
       CAST(count(*) FILTER (WHERE r.correct AND NOT o.correct) AS BIGINT) AS n_second_only,
       CAST(count(*) AS BIGINT) AS n_queries
FROM paired_outcomes AS o
JOIN ref AS r ON r.query_id = o.query_id
WHERE o.system <> $reference
GROUP BY o.system
ORDER BY o.system
