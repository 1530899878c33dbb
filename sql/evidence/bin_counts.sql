-- name: evidence/bin_counts
-- description: Per technique, model and bin b (all B bins, empty ones included): X_b training
-- description: queries in the bin, W_b correct and Y_b wrong among them (docs/methods.md §3).
-- input: evidence_calibrated (technique, model, query_id, correct, bin)  evidence/calibrated
-- input: evidence_training (model, query_id)  the training queries of each model
-- input: evidence_calibration (technique, model)  evidence/calibration
-- input: evidence_bin_ids (bin)  0 .. B-1 (a frame: no recursive CTE, for Spark)
WITH grid AS (
    SELECT c.technique, c.model, CAST(b.bin AS INTEGER) AS bin
    FROM evidence_calibration AS c CROSS JOIN evidence_bin_ids AS b
),
counts AS (
    SELECT z.technique, z.model, z.bin,
           count(*) AS n_bin,
           sum(CASE WHEN z.correct THEN 1 ELSE 0 END) AS n_match_bin
    FROM evidence_calibrated AS z
    JOIN evidence_training AS t ON z.model = t.model AND z.query_id = t.query_id
    GROUP BY z.technique, z.model, z.bin
)
SELECT g.technique, g.model, g.bin,
       CAST(coalesce(c.n_bin, 0) AS BIGINT) AS n_bin,
       CAST(coalesce(c.n_match_bin, 0) AS BIGINT) AS n_match_bin,
       CAST(coalesce(c.n_bin - c.n_match_bin, 0) AS BIGINT) AS n_mismatch_bin
FROM grid AS g
LEFT JOIN counts AS c ON g.technique = c.technique AND g.model = c.model AND g.bin = c.bin
ORDER BY g.technique, g.model, g.bin
