-- name: metrics/average_precision
-- description: mAP per technique (SPEC 1): the mean, over queries with non-empty GT, of the average
-- description: precision of the full ranked reference list (similarity desc, ties by ref_id asc):
-- description: AP(q) = (1 / |GT(q)|) * sum over GT refs g of (GT refs ranked at or above g) / rank(g).
-- description: Queries with empty GT are left out; a technique with no such query has no row.
-- param: dataset  the dataset id
WITH ap_gt AS (
    SELECT query_id, ref_id FROM ground_truth WHERE dataset = $dataset
),
ap_n_relevant AS (
    SELECT query_id, count(*) AS n_relevant FROM ap_gt GROUP BY query_id
),
ap_ranked AS (
    SELECT s.technique, s.query_id, s.ref_id,
           row_number() OVER (PARTITION BY s.technique, s.query_id ORDER BY s.similarity DESC, s.ref_id ASC) AS ref_rank
    FROM scores AS s
    WHERE s.dataset = $dataset AND s.query_id IN (SELECT query_id FROM ap_n_relevant)
),
ap_hits AS (
    SELECT r.technique, r.query_id, r.ref_rank,
           row_number() OVER (PARTITION BY r.technique, r.query_id ORDER BY r.ref_rank) AS n_relevant_so_far
    FROM ap_ranked AS r
    JOIN ap_gt AS g ON r.query_id = g.query_id AND r.ref_id = g.ref_id
),
ap_query AS (
    SELECT h.technique, h.query_id,
           sum(CAST(h.n_relevant_so_far AS DOUBLE) / h.ref_rank) / max(n.n_relevant) AS average_precision
    FROM ap_hits AS h
    JOIN ap_n_relevant AS n ON h.query_id = n.query_id
    GROUP BY h.technique, h.query_id
)
SELECT technique,
       count(*) AS n_queries_with_gt,
       avg(average_precision) AS map
FROM ap_query
GROUP BY technique
ORDER BY technique
