-- name: outcomes/outcomes
-- description: Per technique and query (docs/methods.md §0): top-1 match m(q) = argmax_r S[q, r] with ties to
-- description: the lowest ref id, its score, the runner-up score (max over the other refs, so a tie
-- description: repeats the top-1 score; metrics/list_tops), correct = m(q) in GT(q) (a GT ref ranked
-- description: first), and the 1-based rank of the best-ranked GT ref in the order (similarity desc,
-- description: ref_id asc; metrics/gt_ranks); null for empty GT.
-- param: dataset  the dataset id
-- input: list_tops (technique, query_id, top1_ref_id, top1_score, top2_score)  metrics/list_tops
-- input: gt_ranks (technique, query_id, gt_rank)  metrics/gt_ranks
WITH oc_best AS (
    SELECT technique, query_id, min(gt_rank) AS first_correct_rank FROM gt_ranks GROUP BY technique, query_id
)
SELECT $dataset AS dataset,
       t.technique,
       t.query_id,
       t.top1_ref_id,
       t.top1_score,
       t.top2_score,
       coalesce(b.first_correct_rank = 1, false) AS correct,
       CAST(b.first_correct_rank AS INTEGER) AS first_correct_rank
FROM list_tops AS t
LEFT JOIN oc_best AS b ON b.technique = t.technique AND b.query_id = t.query_id
ORDER BY t.technique, t.query_id
