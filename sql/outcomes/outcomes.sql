-- name: outcomes/outcomes
-- description: Per technique and query (docs/methods.md §0): top-1 match m(q) = argmax_r S[q, r] with ties to
-- description: the lowest ref id, its score, the runner-up score (max over the other refs, so a tie
-- description: repeats the top-1 score), correct = m(q) in GT(q) (a GT ref ranked first), and the
-- description: 1-based rank of the best-ranked GT ref in the order (similarity desc, ref_id asc);
-- description: null for empty GT. From the ranks of metrics/list_ranks (one pass over the scores).
-- param: dataset  the dataset id
-- input: list_ranks (technique, query_id, gt_rank, top1_ref_id, top1_score, top2_score)  metrics/list_ranks
SELECT $dataset AS dataset,
       technique,
       query_id,
       any_value(top1_ref_id) AS top1_ref_id,
       any_value(top1_score) AS top1_score,
       any_value(top2_score) AS top2_score,
       coalesce(min(gt_rank) = 1, false) AS correct,
       CAST(min(gt_rank) AS INTEGER) AS first_correct_rank
FROM list_ranks
GROUP BY technique, query_id
ORDER BY technique, query_id
