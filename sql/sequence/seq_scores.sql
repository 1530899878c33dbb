-- name: sequence/seq_scores
-- description: Sequence matching (docs/methods.md §13) for the queries [$q_lo, $q_hi):
-- description: seq_S[q, r] = max over velocities v of the mean over k in [-h, h], valid, of
-- description: N[q + k, r + o], o = floor(v k + 0.5). The window along each diagonal is a join of
-- description: the normalised rows with the offsets: row (q', r') of N is term k of cell
-- description: (q' - k, r' - o); only cells with 0 <= q < Q (the range asked) and 0 <= r < R are kept,
-- description: and a term exists only where (q + k, r + o) is a stored cell, so the mean runs over
-- description: the valid terms. Grouped by (q, r, v) for the mean (one integer key, the slot
-- description: ((q - q_lo) R + r) |V| + v's index), then by the cell (q, r) for the max.
-- description: The k = 0 term is always valid, so no cell is empty. Each term is rounded to a whole
-- description: multiple of $quantum (a power of two far below the values' scale) and the terms are
-- description: summed as integers: the mean is the same in any order (any thread count, any engine).
-- param: q_lo    the first query id computed (inclusive)
-- param: q_hi    the last query id computed (exclusive)
-- param: n_refs  R, the dataset's number of references
-- param: quantum  the resolution of the terms (a power of two)
-- param: n_velocities  |V|, the number of velocities (rows of seq_offsets per k)
-- input: seq_normalised (query_id, ref_id, normalised)  sequence/normalised over [q_lo - h, q_hi + h)
-- input: seq_offsets (velocity_index, k, dr)  one row per velocity v (its index 0..|V|-1) and offset k: dr = floor(v k + 0.5)
WITH ss_units AS (
    SELECT query_id, ref_id, CAST(round(normalised / $quantum) AS BIGINT) AS units FROM seq_normalised
),
ss_terms AS (
    SELECT ((CAST(n.query_id AS BIGINT) - o.k - $q_lo) * $n_refs + n.ref_id - o.dr) * $n_velocities + o.velocity_index
               AS slot,
           n.units
    FROM ss_units AS n
    CROSS JOIN seq_offsets AS o
    WHERE n.query_id - o.k >= $q_lo AND n.query_id - o.k < $q_hi
      AND n.ref_id - o.dr >= 0 AND n.ref_id - o.dr < $n_refs
),
ss_means AS (
    SELECT slot // $n_velocities AS cell, CAST(sum(units) AS DOUBLE) * $quantum / count(*) AS mean_n
    FROM ss_terms
    GROUP BY slot
)
SELECT CAST($q_lo + cell // $n_refs AS INTEGER) AS query_id,
       CAST(cell % $n_refs AS INTEGER) AS ref_id,
       max(mean_n) AS similarity
FROM ss_means
GROUP BY cell
