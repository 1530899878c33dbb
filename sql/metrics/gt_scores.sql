-- name: metrics/gt_scores
-- description: The stored similarity of every GT ref in every list (technique, query) of a dataset
-- description: (docs/methods.md §1): the rows metrics/gt_ranks ranks. Under top-K storage a GT ref
-- description: the list left out has no row. Written as a semi-join, so that the planner sees few rows
-- description: (a plain join is estimated as large as `scores`, and gt_ranks would then hash the scores).
-- param: dataset  the dataset id
SELECT s.technique, s.query_id, s.ref_id, s.similarity
FROM scores AS s
WHERE s.dataset = $dataset
  AND EXISTS (SELECT 1 FROM ground_truth AS g
              WHERE g.dataset = $dataset AND g.query_id = s.query_id AND g.ref_id = s.ref_id)
