-- name: metrics/gt_scores
-- description: The stored similarity of every GT ref in every list (technique, query) of a dataset
-- description: (docs/methods.md §1): the rows metrics/list_ranks ranks. Under top-K storage a GT ref
-- description: the list left out has no row.
-- param: dataset  the dataset id
SELECT s.technique, s.query_id, s.ref_id, s.similarity
FROM scores AS s
JOIN ground_truth AS g ON g.dataset = $dataset AND g.query_id = s.query_id AND g.ref_id = s.ref_id
WHERE s.dataset = $dataset
