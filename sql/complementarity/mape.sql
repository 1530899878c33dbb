-- name: complementarity/mape
-- description: Maximum achievable performance estimate of a pair (docs/methods.md §2): MAPE = (T + W + X) / Y,
-- description: the accuracy of an oracle that picks whichever of A, B is right. Y >= 1 for every
-- description: pair present. Reads pair_contingency (complementarity/pair_contingency).
-- input: pair_contingency (dataset, primary, secondary, both_correct, primary_only, secondary_only, n_queries)
SELECT dataset,
       "primary",
       secondary,
       CAST(secondary_only + primary_only + both_correct AS DOUBLE) / n_queries AS mape
FROM pair_contingency
ORDER BY dataset, "primary", secondary
