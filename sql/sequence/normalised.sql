-- name: sequence/normalised
-- description: The per-query normalised similarity N of docs/methods.md §13, for the queries
-- description: [$q_lo, $q_hi) of one technique's full score matrix: minmax = (S - min) / (max - min),
-- description: zscore = (S - mean) / sd (population sd), none = S; min, max, mean and sd over the
-- description: query's whole similarity vector. A constant vector (max = min) becomes 0 under minmax
-- description: and zscore. The mean and the variance are sums of whole multiples of $quantum and
-- description: $quantum_sq (powers of two far below the values' scale), summed as integers, so they
-- description: are exact and the same in any order: bit-identical for any thread count or engine.
-- param: dataset      the dataset id
-- param: technique    the source technique id (stored in full: top_k null or K = R)
-- param: normalise    'minmax', 'zscore' or 'none'
-- param: q_lo         the first query id wanted (inclusive)
-- param: q_hi         the last query id wanted (exclusive)
-- param: quantum      the resolution of the mean's terms (a power of two)
-- param: quantum_sq   the resolution of the variance's terms (a power of two)
WITH sn_rows AS (
    SELECT query_id, ref_id, CAST(similarity AS DOUBLE) AS s
    FROM scores
    WHERE dataset = $dataset AND technique = $technique AND query_id >= $q_lo AND query_id < $q_hi
),
sn_stats AS (
    SELECT query_id, min(s) AS lo, max(s) AS hi,
           CAST(sum(CAST(round(s / $quantum) AS BIGINT)) AS DOUBLE) * $quantum / count(*) AS mu
    FROM sn_rows
    GROUP BY query_id
),
sn_spread AS (
    SELECT r.query_id,
           sqrt(CAST(sum(CAST(round((r.s - t.mu) * (r.s - t.mu) / $quantum_sq) AS BIGINT)) AS DOUBLE)
                * $quantum_sq / count(*)) AS sd
    FROM sn_rows AS r
    JOIN sn_stats AS t ON t.query_id = r.query_id
    WHERE $normalise = 'zscore'
    GROUP BY r.query_id
)
SELECT r.query_id,
       r.ref_id,
       CASE WHEN $normalise = 'none' THEN r.s
            WHEN t.hi = t.lo THEN CAST(0 AS DOUBLE)
            WHEN $normalise = 'zscore' THEN CASE WHEN d.sd > 0 THEN (r.s - t.mu) / d.sd ELSE CAST(0 AS DOUBLE) END
            ELSE (r.s - t.lo) / (t.hi - t.lo) END AS normalised
FROM sn_rows AS r
JOIN sn_stats AS t ON t.query_id = r.query_id
LEFT JOIN sn_spread AS d ON d.query_id = r.query_id
