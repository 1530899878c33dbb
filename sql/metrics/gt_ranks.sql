-- name: metrics/gt_ranks
-- description: The rank of every stored GT ref in its list (docs/methods.md §0, §1), the one place ranks
-- description: are taken: per list (technique, query) and GT ref of gt_scores, gt_rank = 1 + the refs
-- description: of the list ranked above it in the order (similarity desc, ref_id asc). One pass over
-- description: the scores, each row compared with its list's GT refs; the rows ranked above a GT ref are
-- description: counted by a number given to each GT ref (one integer key, not three). outcomes/outcomes
-- description: (the best GT ref's rank) and metrics/average_precision (every GT ref's) read it.
-- param: dataset  the dataset id
-- input: gt_scores (technique, query_id, ref_id, similarity)  metrics/gt_scores
WITH gr_gt AS (
    SELECT technique, query_id, ref_id, similarity, row_number() OVER (ORDER BY technique, query_id, ref_id) AS gt_no
    FROM gt_scores
),
gr_above AS (
    SELECT g.gt_no, count(*) AS n_above
    FROM scores AS s
    JOIN gr_gt AS g ON g.technique = s.technique AND g.query_id = s.query_id
    WHERE s.dataset = $dataset
      AND (s.similarity > g.similarity OR (s.similarity = g.similarity AND s.ref_id < g.ref_id))
    GROUP BY g.gt_no
)
SELECT g.technique,
       g.query_id,
       g.ref_id AS gt_ref_id,
       CAST(1 + coalesce(a.n_above, 0) AS INTEGER) AS gt_rank
FROM gr_gt AS g
LEFT JOIN gr_above AS a ON a.gt_no = g.gt_no
