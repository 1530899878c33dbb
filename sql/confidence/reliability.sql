-- name: confidence/reliability
-- description: Reliability of calibrated probabilities (docs/methods.md §12): per system and non-empty bin of
-- description: p (B equal-width bins over [0, 1], bin = min(floor(p B), B - 1), so 1.0 falls in the last),
-- description: the count n_b, mean p, observed accuracy (mean correct) and the sum of squared errors
-- description: (p - correct)^2, from which ECE and the Brier score follow (confidence/calibration_error).
-- param: bins  the number of equal-width bins B (>= 1)
-- input: calibrated_outcomes (system, correct, p)  one row per system and query, p in [0, 1]
WITH binned AS (
    SELECT system, p, CAST(CASE WHEN correct THEN 1 ELSE 0 END AS DOUBLE) AS hit,
           CAST(CASE WHEN floor(p * $bins) >= $bins THEN $bins - 1 ELSE floor(p * $bins) END AS INTEGER) AS bin
    FROM calibrated_outcomes
)
SELECT system, bin,
       CAST(count(*) AS BIGINT) AS n_bin,
       avg(p) AS mean_p,
       avg(hit) AS accuracy,
       sum((p - hit) * (p - hit)) AS squared_error
FROM binned
GROUP BY system, bin
ORDER BY system, bin
