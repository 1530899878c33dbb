-- name: complementarity/complementarity
-- description: Complementarity of the secondary B with the primary A (docs/methods.md §2): C_BA = T / M with
-- description: M = T + F, the queries A gets wrong. Edge rule (the only place it lives): NaN when
-- description: M = 0 (A is never wrong). Reads pair_contingency (the output of
-- description: complementarity/pair_contingency, for one or more datasets).
-- input: pair_contingency (dataset, primary, secondary, secondary_only, both_wrong)
SELECT dataset,
       "primary",
       secondary,
       CASE WHEN secondary_only + both_wrong = 0 THEN CAST('NaN' AS DOUBLE)
            ELSE CAST(secondary_only AS DOUBLE) / (secondary_only + both_wrong) END AS complementarity
FROM pair_contingency
ORDER BY dataset, "primary", secondary
