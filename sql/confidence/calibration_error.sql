-- name: confidence/calibration_error
-- description: Expected calibration error ECE = sum over non-empty bins of n_b / N |mean p_b - accuracy_b| and
-- description: the Brier score mean((p - correct)^2), per system (docs/methods.md §12).
-- input: reliability_bins (system, n_bin, mean_p, accuracy, squared_error)  confidence/reliability
SELECT system,
       sum(n_bin * abs(mean_p - accuracy)) / sum(n_bin) AS ece,
       sum(squared_error) / sum(n_bin) AS brier
FROM reliability_bins
GROUP BY system
ORDER BY system
