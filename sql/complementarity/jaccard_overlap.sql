-- name: complementarity/jaccard_overlap
-- description: Overlap of the proposed matches (docs/methods.md §2, Decision): with P_t = {(q, m_t(q))} the
-- description: set of (query, proposed top-1 ref) pairs of technique t, jaccard_overlap =
-- description: N_AB / (N_A + N_B - N_AB), N_AB = |P_A n P_B|, N_t = |P_t|; jaccard_distance =
-- description: 1 - jaccard_overlap. Edge rule (the only place it lives): 0/0 (both sets empty) is
-- description: 0, flagged by jaccard_undefined. One row per ordered pair of distinct techniques.
-- param: dataset  the dataset id
WITH o AS (
    SELECT technique, query_id, top1_ref_id FROM outcomes WHERE dataset = $dataset
),
sizes AS (
    SELECT technique, count(*) AS n_proposed FROM o GROUP BY technique
),
shared AS (
    SELECT a.technique AS "primary", b.technique AS secondary, count(*) AS n_shared
    FROM o AS a
    JOIN o AS b ON a.query_id = b.query_id AND a.top1_ref_id = b.top1_ref_id AND a.technique <> b.technique
    GROUP BY a.technique, b.technique
),
pairs AS (
    SELECT sa.technique AS "primary", sb.technique AS secondary,
           sa.n_proposed + sb.n_proposed - coalesce(sh.n_shared, 0) AS n_union,
           coalesce(sh.n_shared, 0) AS n_shared
    FROM sizes AS sa
    JOIN sizes AS sb ON sa.technique <> sb.technique
    LEFT JOIN shared AS sh ON sh."primary" = sa.technique AND sh.secondary = sb.technique
)
SELECT $dataset AS dataset,
       "primary",
       secondary,
       CAST(n_shared AS BIGINT) AS n_shared_matches,
       CAST(n_union AS BIGINT) AS n_union_matches,
       CASE WHEN n_union = 0 THEN 0.0 ELSE CAST(n_shared AS DOUBLE) / n_union END AS jaccard_overlap,
       CASE WHEN n_union = 0 THEN 1.0 ELSE 1.0 - CAST(n_shared AS DOUBLE) / n_union END AS jaccard_distance,
       n_union = 0 AS jaccard_undefined
FROM pairs
ORDER BY "primary", secondary
