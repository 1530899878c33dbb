-- name: metrics/list_ranks
-- description: One aggregate pass over a dataset's stored scores (docs/methods.md §0, §1), the one place
-- description: ranks are taken: per list (technique, query) and stored GT ref (gt_scores), gt_rank =
-- description: 1 + the refs ranked above it in the order (similarity desc, ref_id asc); per list the
-- description: top-1 match (max_by on the key (similarity, -ref_id), whose maximum is the top-1 with
-- description: ties to the lowest ref id), its score and the runner-up score (the two largest
-- description: similarities, max(x, 2): a tie repeats the top-1 score; null when R = 1). A list with
-- description: no stored GT ref has one row, gt_ref_id and gt_rank null. outcomes/outcomes and
-- description: metrics/average_precision read it; a query reading only some columns pays only for those.
-- param: dataset  the dataset id
-- input: gt_scores (technique, query_id, ref_id, similarity)  metrics/gt_scores
WITH lr_pass AS (
    SELECT s.technique, s.query_id, g.ref_id AS gt_ref_id,
           max_by(s.ref_id, (s.similarity, -s.ref_id)) AS top1_ref_id,
           max(s.similarity, 2) AS top_two,
           count(*) FILTER (WHERE s.similarity > g.similarity
                               OR (s.similarity = g.similarity AND s.ref_id < g.ref_id)) AS n_above
    FROM scores AS s
    LEFT JOIN gt_scores AS g ON g.technique = s.technique AND g.query_id = s.query_id
    WHERE s.dataset = $dataset
    GROUP BY s.technique, s.query_id, g.ref_id
)
SELECT technique,
       query_id,
       gt_ref_id,
       CAST(CASE WHEN gt_ref_id IS NULL THEN NULL ELSE 1 + n_above END AS INTEGER) AS gt_rank,
       top1_ref_id,
       list_extract(top_two, 1) AS top1_score,
       list_extract(top_two, 2) AS top2_score
FROM lr_pass
