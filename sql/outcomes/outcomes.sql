-- name: outcomes/outcomes
-- description: Per technique and query (SPEC 0): top-1 match m(q) = argmax_r S[q, r] with ties to
-- description: the lowest ref id, its score, the runner-up score (max over the other refs, so a tie
-- description: repeats the top-1 score), correct = m(q) in GT(q), and the 1-based rank of the
-- description: best-ranked GT ref in the order (similarity desc, ref_id asc); null for empty GT.
-- param: dataset  the dataset id
WITH s AS (
    SELECT technique, query_id, ref_id, similarity FROM scores WHERE dataset = $dataset
),
gt AS (
    SELECT query_id, ref_id FROM ground_truth WHERE dataset = $dataset
),
best AS (
    SELECT technique, query_id, max(similarity) AS top1_score FROM s GROUP BY technique, query_id
),
top1 AS (
    SELECT s.technique, s.query_id, min(s.ref_id) AS top1_ref_id, any_value(b.top1_score) AS top1_score
    FROM s JOIN best AS b ON s.technique = b.technique AND s.query_id = b.query_id AND s.similarity = b.top1_score
    GROUP BY s.technique, s.query_id
),
top2 AS (
    SELECT s.technique, s.query_id, max(s.similarity) AS top2_score
    FROM s JOIN top1 AS t ON s.technique = t.technique AND s.query_id = t.query_id AND s.ref_id <> t.top1_ref_id
    GROUP BY s.technique, s.query_id
),
gt_scores AS (
    SELECT s.technique, s.query_id, s.ref_id, s.similarity
    FROM s JOIN gt ON s.query_id = gt.query_id AND s.ref_id = gt.ref_id
),
best_gt_score AS (
    SELECT technique, query_id, max(similarity) AS similarity FROM gt_scores GROUP BY technique, query_id
),
best_gt AS (
    SELECT g.technique, g.query_id, min(g.ref_id) AS ref_id, any_value(g.similarity) AS similarity
    FROM gt_scores AS g JOIN best_gt_score AS b
      ON g.technique = b.technique AND g.query_id = b.query_id AND g.similarity = b.similarity
    GROUP BY g.technique, g.query_id
),
first_rank AS (
    SELECT bg.technique, bg.query_id, bg.ref_id AS best_gt_ref_id,
           1 + count(*) FILTER (WHERE s.similarity > bg.similarity
                                   OR (s.similarity = bg.similarity AND s.ref_id < bg.ref_id)) AS first_correct_rank
    FROM best_gt AS bg JOIN s ON s.technique = bg.technique AND s.query_id = bg.query_id
    GROUP BY bg.technique, bg.query_id, bg.ref_id
)
SELECT $dataset AS dataset,
       t.technique,
       t.query_id,
       t.top1_ref_id,
       t.top1_score,
       t2.top2_score,
       coalesce(fr.first_correct_rank = 1, false) AS correct,
       CAST(fr.first_correct_rank AS INTEGER) AS first_correct_rank
FROM top1 AS t
LEFT JOIN top2 AS t2 ON t.technique = t2.technique AND t.query_id = t2.query_id
LEFT JOIN first_rank AS fr ON t.technique = fr.technique AND t.query_id = fr.query_id
ORDER BY t.technique, t.query_id
