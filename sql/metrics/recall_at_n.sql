-- name: metrics/recall_at_n
-- description: R@N per technique (docs/methods.md §1): the fraction of ALL queries of the dataset whose best-ranked
-- description: GT reference is among the top N (first_correct_rank <= N, ties by lowest ref id); a query
-- description: with empty GT never counts as a hit but stays in the denominator. R@1 = accuracy.
-- description: Decision: the `queries` recall base of docs/methods.md §1 applies to PR recall only; R@N always
-- description: divides by all queries (the vprbench convention), so R@1 equals accuracy under both.
-- param: dataset  the dataset id
-- param: n        the cut-off N (>= 1)
WITH rn_outcomes AS (
    SELECT technique, first_correct_rank FROM outcomes WHERE dataset = $dataset
)
SELECT technique,
       CAST($n AS INTEGER) AS n,
       count(*) AS n_queries,
       CAST(sum(CASE WHEN first_correct_rank <= $n THEN 1 ELSE 0 END) AS BIGINT) AS n_hit,
       -- edge rule (all of sql/metrics): a ratio with a zero denominator is NULL (NaN in the frame)
       CAST(sum(CASE WHEN first_correct_rank <= $n THEN 1 ELSE 0 END) AS DOUBLE) / NULLIF(count(*), 0) AS recall
FROM rn_outcomes
GROUP BY technique
ORDER BY technique
