-- name: metrics/queries_with_gt
-- description: The number of queries of a dataset with non-empty GT: the recall base of the
-- description: `queries` variant of docs/methods.md §1 (recall = TP / queries with non-empty GT).
-- param: dataset  the dataset id
SELECT count(DISTINCT query_id) AS n_with_gt FROM ground_truth WHERE dataset = $dataset
