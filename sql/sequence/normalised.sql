-- name: sequence/normalised
-- description: The per-query normalised similarity N of docs/methods.md §13, for the queries
-- description: [$q_lo, $q_hi) of one technique's full score matrix: minmax = (S - min) / (max - min),
-- description: zscore = (S - mean) / sd (population sd), none = S; min, max, mean and sd over the
-- description: query's whole similarity vector, in double. A constant vector (max = min) becomes 0
-- description: under minmax and zscore.
-- param: dataset    the dataset id
-- param: technique  the source technique id (stored in full: top_k null or K = R)
-- param: normalise  'minmax', 'zscore' or 'none'
-- param: q_lo       the first query id wanted (inclusive)
-- param: q_hi       the last query id wanted (exclusive)
WITH sn_rows AS (
    SELECT query_id, ref_id, CAST(similarity AS DOUBLE) AS s
    FROM scores
    WHERE dataset = $dataset AND technique = $technique AND query_id >= $q_lo AND query_id < $q_hi
),
sn_stats AS (
    SELECT query_id, min(s) AS lo, max(s) AS hi, avg(s) AS mu, stddev_pop(s) AS sd
    FROM sn_rows
    GROUP BY query_id
)
SELECT r.query_id,
       r.ref_id,
       CASE WHEN $normalise = 'none' THEN r.s
            WHEN t.hi = t.lo THEN CAST(0 AS DOUBLE)
            WHEN $normalise = 'zscore' THEN (r.s - t.mu) / t.sd
            ELSE (r.s - t.lo) / (t.hi - t.lo) END AS normalised
FROM sn_rows AS r
JOIN sn_stats AS t ON t.query_id = r.query_id
