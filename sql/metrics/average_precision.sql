-- name: metrics/average_precision
-- description: mAP per technique (docs/methods.md §1): the mean, over queries with non-empty GT, of the average
-- description: precision of the full ranked reference list (similarity desc, ties by ref_id asc):
-- description: AP(q) = (1 / |GT(q)|) * sum over GT refs g of (GT refs ranked at or above g) / rank(g).
-- description: Queries with empty GT are left out; a technique with no such query has no row.
-- description: Top-K storage: `scores` holds the first n_stored refs of that ranking, so `map` is the AP
-- description: of the stored list (a GT ref left out adds 0): a lower bound. `map_upper` places the
-- description: m GT refs left out right after the list (rank n_stored + j, precision at most
-- description: (h + j) / (n_stored + j) with h GT refs found): an upper bound. n_queries_bounded =
-- description: queries with a GT ref left out; when it is 0, map = map_upper is exact.
-- description: Sums are exact, so independent of the order threads add them (docs/methods.md §1):
-- description: each term (<= 1) is rounded to a multiple of 2^-60 and the integers summed as DECIMAL.
-- description: The ranks come from metrics/gt_ranks (stored GT refs only).
-- param: dataset  the dataset id
-- input: gt_ranks (technique, query_id, gt_ref_id, gt_rank)  metrics/gt_ranks
WITH ap_gt AS (
    SELECT query_id, ref_id FROM ground_truth WHERE dataset = $dataset
),
ap_n_relevant AS (
    SELECT query_id, count(*) AS n_relevant FROM ap_gt GROUP BY query_id
),
ap_lists AS (
    SELECT st.technique, st.query_id, st.n_stored, n.n_relevant
    FROM score_stats AS st JOIN ap_n_relevant AS n ON st.query_id = n.query_id
    WHERE st.dataset = $dataset
),
ap_hits AS (
    SELECT technique, query_id, gt_ref_id AS ref_id, gt_rank AS ref_rank,
           row_number() OVER (PARTITION BY technique, query_id ORDER BY gt_rank) AS n_relevant_so_far
    FROM gt_ranks
),
ap_found AS (
    SELECT technique, query_id,
           sum(CAST(round(CAST(n_relevant_so_far AS DOUBLE) / ref_rank * 1152921504606846976.0) AS DECIMAL(38, 0)))
               AS precision_sum,
           count(*) AS n_found
    FROM ap_hits GROUP BY technique, query_id
),
-- GT refs not in the stored list (none in full storage), numbered j = 1..m per list
ap_missing AS (
    SELECT l.technique, l.query_id, l.n_stored,
           row_number() OVER (PARTITION BY l.technique, l.query_id ORDER BY g.ref_id) AS j
    FROM ap_lists AS l
    JOIN ap_gt AS g ON g.query_id = l.query_id
    LEFT JOIN ap_hits AS h ON h.technique = l.technique AND h.query_id = l.query_id AND h.ref_id = g.ref_id
    WHERE h.ref_id IS NULL
),
ap_missing_best AS (
    SELECT m.technique, m.query_id,
           sum(CAST(round(CAST(coalesce(f.n_found, 0) + m.j AS DOUBLE) / (m.n_stored + m.j)
                          * 1152921504606846976.0) AS DECIMAL(38, 0))) AS precision_sum
    FROM ap_missing AS m
    LEFT JOIN ap_found AS f ON f.technique = m.technique AND f.query_id = m.query_id
    GROUP BY m.technique, m.query_id
),
ap_query AS (
    SELECT l.technique, l.query_id,
           CAST(coalesce(f.precision_sum, 0) AS DOUBLE) / 1152921504606846976.0 / l.n_relevant AS average_precision,
           CAST(coalesce(f.precision_sum, 0) + coalesce(mb.precision_sum, 0) AS DOUBLE) / 1152921504606846976.0
               / l.n_relevant AS average_precision_upper,
           coalesce(f.n_found, 0) < l.n_relevant AS bounded
    FROM ap_lists AS l
    LEFT JOIN ap_found AS f ON f.technique = l.technique AND f.query_id = l.query_id
    LEFT JOIN ap_missing_best AS mb ON mb.technique = l.technique AND mb.query_id = l.query_id
)
SELECT technique,
       count(*) AS n_queries_with_gt,
       CAST(sum(CAST(round(average_precision * 1152921504606846976.0) AS DECIMAL(38, 0))) AS DOUBLE)
           / 1152921504606846976.0 / count(*) AS map,
       CAST(sum(CAST(round(average_precision_upper * 1152921504606846976.0) AS DECIMAL(38, 0))) AS DOUBLE)
           / 1152921504606846976.0 / count(*) AS map_upper,
       CAST(sum(CASE WHEN bounded THEN 1 ELSE 0 END) AS BIGINT) AS n_queries_bounded
FROM ap_query
GROUP BY technique
ORDER BY technique
