-- name: switching/dataset_complementarity
-- description: Dataset-level complementarity C_BA = T / (T + F) (docs/methods.md §2) of every technique B with
-- description: every other technique A (the reference), on each model's training queries: T = A wrong
-- description: and B correct, T + F = A wrong; NULL when A is never wrong. The ranking key of the
-- description: `dataset` ranking variant of SwitchHit (docs/methods.md §4).
-- input: evidence_values (technique, query_id, correct)  evidence/values
-- input: evidence_training (model, query_id)  the training queries of each model
WITH pairs AS (
    SELECT t.model, a.technique AS reference, b.technique, a.correct AS reference_correct, b.correct
    FROM evidence_values AS a
    JOIN evidence_values AS b ON a.query_id = b.query_id AND a.technique <> b.technique
    JOIN evidence_training AS t ON t.query_id = a.query_id
),
counts AS (
    SELECT model, reference, technique,
           CAST(sum(CASE WHEN NOT reference_correct AND correct THEN 1 ELSE 0 END) AS BIGINT) AS n_secondary_only,
           CAST(sum(CASE WHEN NOT reference_correct THEN 1 ELSE 0 END) AS BIGINT) AS n_reference_wrong
    FROM pairs
    GROUP BY model, reference, technique
)
SELECT model, reference, technique, n_secondary_only, n_reference_wrong,
       CASE WHEN n_reference_wrong > 0 THEN CAST(n_secondary_only AS DOUBLE) / n_reference_wrong END AS complementarity
FROM counts
ORDER BY model, reference, technique
