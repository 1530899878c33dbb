-- name: outcomes/stored
-- description: The outcomes of a dataset as ingest stored them (table outcomes, computed from the
-- description: full matrices, docs/methods.md §0): the input of the statistics that read outcomes as a step.
-- param: dataset  the dataset id
SELECT technique, query_id, top1_ref_id, top1_score, top2_score, correct, first_correct_rank
FROM outcomes
WHERE dataset = $dataset
