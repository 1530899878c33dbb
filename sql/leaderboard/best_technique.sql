-- name: leaderboard/best_technique
-- description: The best single technique of a dataset (docs/methods.md §14): the highest accuracy
-- description: (correct / queries, table outcomes), ties by technique id; with its counts.
-- param: dataset  the dataset id
WITH counts AS (
    SELECT technique,
           CAST(count(*) FILTER (WHERE correct) AS BIGINT) AS n_correct,
           CAST(count(*) AS BIGINT) AS n_queries
    FROM outcomes
    WHERE dataset = $dataset
    GROUP BY technique
)
SELECT technique, n_correct, n_queries
FROM counts
ORDER BY CAST(n_correct AS DOUBLE) / n_queries DESC, technique
LIMIT 1
