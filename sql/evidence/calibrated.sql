-- name: evidence/calibrated
-- description: Calibrated evidence z in [0, 1] and its bin for every technique, model and query
-- description: (docs/methods.md §3): `minmax` z = clip((s - min) / (max - min), 0, 1) with the model's training
-- description: min and max (z = 0 when max = min); `raw` z = clip(s, 0, 1). Bin of z:
-- description: min(floor(z * B), B - 1), so 1.0 falls in the last bin.
-- input: evidence_values (technique, query_id, top1_ref_id, correct, value)  evidence/values
-- input: evidence_calibration (technique, model, value_min, value_max)  evidence/calibration
-- param: calibration  'minmax' or 'raw'
-- param: bins         the number of equal bins B (>= 1)
WITH scaled AS (
    SELECT v.technique, c.model, v.query_id, v.top1_ref_id, v.correct, v.value,
           CASE WHEN $calibration = 'raw' THEN v.value
                WHEN c.value_max = c.value_min THEN 0.0
                ELSE (v.value - c.value_min) / (c.value_max - c.value_min)
           END AS z_unclipped
    FROM evidence_values AS v
    JOIN evidence_calibration AS c ON v.technique = c.technique
),
clipped AS (
    SELECT technique, model, query_id, top1_ref_id, correct, value,
           CASE WHEN z_unclipped < 0.0 THEN 0.0 WHEN z_unclipped > 1.0 THEN 1.0 ELSE z_unclipped END AS z
    FROM scaled
)
SELECT technique, model, query_id, top1_ref_id, correct, value, z,
       CAST(CASE WHEN floor(z * $bins) >= $bins THEN $bins - 1 ELSE floor(z * $bins) END AS INTEGER) AS bin
FROM clipped
ORDER BY technique, model, query_id
