-- name: complementarity/pair_table
-- description: Every docs/methods.md §2 statistic of each ordered pair (primary, secondary) of distinct
-- description: techniques, both among $techniques: the 2x2 counts of pair_contingency beside C_BA
-- description: (pair_complementarity), MAPE (pair_mape) and the Jaccard overlap of the proposed matches
-- description: (pair_jaccard), one row per pair, sorted by primary, secondary.
-- param: techniques  list of technique ids both members of a pair are taken from
-- input: pair_contingency (dataset, primary, secondary, both_correct, primary_only, secondary_only, both_wrong, n_queries)
-- input: pair_complementarity (dataset, primary, secondary, complementarity)
-- input: pair_mape (dataset, primary, secondary, mape)
-- input: pair_jaccard (dataset, primary, secondary, jaccard_overlap, jaccard_distance, jaccard_undefined)
SELECT c.dataset, c."primary", c.secondary, c.both_correct, c.primary_only, c.secondary_only, c.both_wrong,
       c.n_queries, k.complementarity, m.mape, j.jaccard_overlap, j.jaccard_distance, j.jaccard_undefined
FROM pair_contingency AS c
LEFT JOIN pair_complementarity AS k
  ON k.dataset = c.dataset AND k."primary" = c."primary" AND k.secondary = c.secondary
LEFT JOIN pair_mape AS m ON m.dataset = c.dataset AND m."primary" = c."primary" AND m.secondary = c.secondary
LEFT JOIN pair_jaccard AS j ON j.dataset = c.dataset AND j."primary" = c."primary" AND j.secondary = c.secondary
WHERE list_contains($techniques, c."primary") AND list_contains($techniques, c.secondary)
ORDER BY c."primary", c.secondary
