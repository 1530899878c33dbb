-- name: metrics/accuracy
-- description: Accuracy of every technique of a dataset (docs/methods.md §1): n_correct = queries whose
-- description: top-1 match is in GT(q), n_queries = all queries of the technique (table outcomes),
-- description: accuracy = n_correct / n_queries (= R@1). Integer counts, so exact in any order.
-- param: dataset  the dataset id
SELECT technique,
       CAST(count(*) FILTER (WHERE correct) AS BIGINT) AS n_correct,
       CAST(count(*) AS BIGINT) AS n_queries,
       CAST(count(*) FILTER (WHERE correct) AS DOUBLE) / count(*) AS accuracy
FROM outcomes
WHERE dataset = $dataset
GROUP BY technique
ORDER BY technique
