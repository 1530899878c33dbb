-- name: metrics/gt_ranks
-- description: The rank of every stored GT ref in its list (docs/methods.md §0, §1), the one place ranks
-- description: are taken: per list (technique, query) and GT ref of gt_scores, gt_rank = 1 + the refs
-- description: of the list ranked above it in the order (similarity desc, ref_id asc). One pass over
-- description: the scores, each row compared with its list's GT refs. outcomes/outcomes (the best GT
-- description: ref's rank) and metrics/average_precision (every GT ref's) read it.
-- param: dataset  the dataset id
-- input: gt_scores (technique, query_id, ref_id, similarity)  metrics/gt_scores
SELECT g.technique,
       g.query_id,
       g.ref_id AS gt_ref_id,
       CAST(1 + count(*) FILTER (WHERE s.similarity > g.similarity
                                    OR (s.similarity = g.similarity AND s.ref_id < g.ref_id)) AS INTEGER) AS gt_rank
FROM scores AS s
JOIN gt_scores AS g ON g.technique = s.technique AND g.query_id = s.query_id
WHERE s.dataset = $dataset
GROUP BY g.technique, g.query_id, g.ref_id
