-- name: metrics/protocol_sweep
-- description: R@1 and R@5 of every technique for each value of the input sweep_values(value),
-- description: recomputed from the stored top-5 lists, not from the ingested GT (docs/methods.md §11). Each
-- description: query's stored refs are ranked by similarity desc, ties to the lowest ref id; a listed ref is a
-- description: hit when its gap to the query is within the value: protocol 'tolerance' (frame-aligned ids):
-- description: |ref_id - query_id| <= n; protocol 'radius' (stored positions): (xq - xr)^2 + (yq - yr)^2 <=
-- description: radius^2, inclusive. R@N = hits among the top N / all queries of the dataset (a query without
-- description: a hit stays in the denominator). Counts are integer sums, so the result is order-independent.
-- param: dataset   the dataset id
-- param: protocol  'tolerance' or 'radius'
-- input: sweep_values (value)  the tolerances (frames) or radii (metres) to evaluate
WITH sw_ranked AS (
    SELECT technique, query_id, ref_id,
           row_number() OVER (PARTITION BY technique, query_id ORDER BY similarity DESC, ref_id) AS rank_in_list
    FROM scores
    WHERE dataset = $dataset
),
sw_top5 AS (
    SELECT technique, query_id, ref_id, rank_in_list FROM sw_ranked WHERE rank_in_list <= 5
),
sw_query_pos AS (
    SELECT image_id, x, y FROM positions WHERE dataset = $dataset AND side = 'query'
),
sw_ref_pos AS (
    SELECT image_id, x, y FROM positions WHERE dataset = $dataset AND side = 'ref'
),
sw_gaps AS (
    -- the protocol's gap between a listed ref and its query: frames, or squared metres
    SELECT t.technique, t.query_id, t.rank_in_list,
           CASE WHEN $protocol = 'tolerance' THEN CAST(abs(t.ref_id - t.query_id) AS DOUBLE)
                ELSE (q.x - r.x) * (q.x - r.x) + (q.y - r.y) * (q.y - r.y) END AS gap
    FROM sw_top5 t
    LEFT JOIN sw_query_pos q ON q.image_id = t.query_id
    LEFT JOIN sw_ref_pos r ON r.image_id = t.ref_id
),
sw_per_query AS (
    SELECT technique, query_id,
           min(CASE WHEN rank_in_list = 1 THEN gap END) AS gap_1,
           min(gap) AS gap_5
    FROM sw_gaps
    GROUP BY technique, query_id
),
sw_limits AS (
    SELECT DISTINCT CAST(value AS DOUBLE) AS value,
           CASE WHEN $protocol = 'tolerance' THEN CAST(value AS DOUBLE)
                ELSE CAST(value AS DOUBLE) * CAST(value AS DOUBLE) END AS max_gap
    FROM sweep_values
),
sw_dataset AS (
    SELECT CAST(n_queries AS BIGINT) AS n_queries FROM datasets WHERE dataset = $dataset
),
sw_hits AS (
    SELECT p.technique, v.value,
           CAST(sum(CASE WHEN p.gap_1 <= v.max_gap THEN 1 ELSE 0 END) AS BIGINT) AS n_hit_1,
           CAST(sum(CASE WHEN p.gap_5 <= v.max_gap THEN 1 ELSE 0 END) AS BIGINT) AS n_hit_5
    FROM sw_per_query p
    CROSS JOIN sw_limits v
    GROUP BY p.technique, v.value
)
SELECT h.technique,
       h.value,
       d.n_queries,
       h.n_hit_1,
       h.n_hit_5,
       -- edge rule (all of sql/metrics): a ratio with a zero denominator is NULL (NaN in the frame)
       CAST(h.n_hit_1 AS DOUBLE) / NULLIF(d.n_queries, 0) AS r_at_1,
       CAST(h.n_hit_5 AS DOUBLE) / NULLIF(d.n_queries, 0) AS r_at_5
FROM sw_hits h
CROSS JOIN sw_dataset d
ORDER BY h.technique, h.value
