-- name: metrics/list_tops
-- description: The head of every list (technique, query) of a dataset (docs/methods.md §0), in one aggregate
-- description: pass over the scores: the top-1 match m(q) (max_by on the key (similarity, -ref_id), whose
-- description: maximum is the top-1 with ties to the lowest ref id), its score and the runner-up score,
-- description: from the two largest similarities (max(x, 2): a tie for first repeats the top-1 score;
-- description: null when R = 1).
-- param: dataset  the dataset id
WITH lt_pass AS (
    SELECT technique, query_id,
           max_by(ref_id, (similarity, -ref_id)) AS top1_ref_id,
           max(similarity, 2) AS top_two
    FROM scores
    WHERE dataset = $dataset
    GROUP BY technique, query_id
)
SELECT technique,
       query_id,
       top1_ref_id,
       list_extract(top_two, 1) AS top1_score,
       list_extract(top_two, 2) AS top2_score
FROM lt_pass
