-- name: evidence/calibration
-- description: Per technique and model (a model is trained on the queries evidence_training lists
-- description: for it): training size, correct (W) and wrong (Y) training queries, the prior
-- description: P(M) = W / (W + Y) (docs/methods.md §3), and the min and max evidence value over the training
-- description: queries (the `minmax` calibration).
-- input: evidence_values (technique, query_id, value, correct)  evidence/values
-- input: evidence_training (model, query_id)  the training queries of each model
SELECT v.technique,
       t.model,
       CAST(count(*) AS BIGINT) AS n_train,
       CAST(sum(CASE WHEN v.correct THEN 1 ELSE 0 END) AS BIGINT) AS n_match,
       CAST(sum(CASE WHEN v.correct THEN 0 ELSE 1 END) AS BIGINT) AS n_mismatch,
       CAST(sum(CASE WHEN v.correct THEN 1 ELSE 0 END) AS DOUBLE) / count(*) AS prior_match,
       min(v.value) AS value_min,
       max(v.value) AS value_max
FROM evidence_values AS v
JOIN evidence_training AS t ON v.query_id = t.query_id
GROUP BY v.technique, t.model
ORDER BY v.technique, t.model
