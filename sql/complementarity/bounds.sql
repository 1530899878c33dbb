-- name: complementarity/bounds
-- description: Bounds of C_BA over a set of datasets (docs/methods.md §2, thesis eqs. 3.4-3.6): per ordered
-- description: pair, n_datasets = datasets where both techniques exist, lower L = min, median Q,
-- description: upper U = max of C_BA over those datasets where it is defined (NaN values, A never
-- description: wrong, are left out; all-NaN gives NULL). Reads pair_complementarity, e.g.
-- description: complementarity/complementarity over several datasets or the complementarity_pairs table.
-- input: pair_complementarity (dataset, primary, secondary, complementarity)
WITH c AS (
    SELECT dataset, "primary", secondary,
           CASE WHEN isnan(complementarity) THEN NULL ELSE complementarity END AS complementarity
    FROM pair_complementarity
)
SELECT "primary",
       secondary,
       CAST(count(*) AS BIGINT) AS n_datasets,
       CAST(count(complementarity) AS BIGINT) AS n_defined,
       min(complementarity) AS lower,
       percentile_cont(0.5) WITHIN GROUP (ORDER BY complementarity) AS median,
       max(complementarity) AS upper
FROM c
GROUP BY "primary", secondary
ORDER BY "primary", secondary
