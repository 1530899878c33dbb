-- name: outcomes/outcomes
-- description: Per technique and query (docs/methods.md §0): top-1 match m(q) = argmax_r S[q, r] with ties to
-- description: the lowest ref id, its score, the runner-up score (max over the other refs, so a tie
-- description: repeats the top-1 score), correct = m(q) in GT(q), and the 1-based rank of the
-- description: best-ranked GT ref in the order (similarity desc, ref_id asc); null for empty GT.
-- description: Two passes over the scores: the GT refs' rows give each list's best GT ref, then one
-- description: aggregate pass gives the top-1 (max_by on the key (similarity, -ref_id): its maximum is the
-- description: top-1 with ties to the lowest ref id), the two largest similarities (max(x, 2)) and the
-- description: refs ranked above the best GT ref.
-- param: dataset  the dataset id
WITH best_gt AS (
    SELECT s.technique, s.query_id,
           max_by(s.ref_id, (s.similarity, -s.ref_id)) AS gt_ref_id,
           max(s.similarity) AS gt_similarity
    FROM scores AS s
    JOIN ground_truth AS g ON g.dataset = $dataset AND g.query_id = s.query_id AND g.ref_id = s.ref_id
    WHERE s.dataset = $dataset
    GROUP BY s.technique, s.query_id
),
per_list AS (
    SELECT s.technique, s.query_id,
           max_by(s.ref_id, (s.similarity, -s.ref_id)) AS top1_ref_id,
           max(s.similarity, 2) AS top_two,
           count(*) FILTER (WHERE s.similarity > b.gt_similarity
                               OR (s.similarity = b.gt_similarity AND s.ref_id < b.gt_ref_id)) AS n_above_gt,
           any_value(b.gt_ref_id) AS gt_ref_id
    FROM scores AS s
    LEFT JOIN best_gt AS b ON b.technique = s.technique AND b.query_id = s.query_id
    WHERE s.dataset = $dataset
    GROUP BY s.technique, s.query_id
)
SELECT $dataset AS dataset,
       technique,
       query_id,
       top1_ref_id,
       list_extract(top_two, 1) AS top1_score,
       list_extract(top_two, 2) AS top2_score,
       coalesce(gt_ref_id = top1_ref_id, false) AS correct,
       CAST(CASE WHEN gt_ref_id IS NULL THEN NULL ELSE 1 + n_above_gt END AS INTEGER) AS first_correct_rank
FROM per_list
ORDER BY technique, query_id
