-- name: metrics/recall_at_n
-- description: R@N per technique (docs/methods.md §1) for each cut-off N of the input recall_cutoffs: the
-- description: fraction of ALL queries of the dataset whose best-ranked GT reference is among the top N
-- description: (first_correct_rank <= N, ties by lowest ref id); a query with empty GT never counts as a
-- description: hit but stays in the denominator. R@1 = accuracy.
-- description: Decision: the `queries` recall base of docs/methods.md §1 applies to PR recall only; R@N always
-- description: divides by all queries (the vprbench convention), so R@1 equals accuracy under both.
-- input: technique_results (technique, first_correct_rank)  the outcomes (outcomes/stored or outcomes/outcomes)
-- input: recall_cutoffs (n)  the cut-offs N (>= 1)
WITH rn_cut AS (
    SELECT DISTINCT CAST(n AS INTEGER) AS n FROM recall_cutoffs
)
SELECT o.technique,
       c.n,
       count(*) AS n_queries,
       CAST(count(*) FILTER (WHERE o.first_correct_rank <= c.n) AS BIGINT) AS n_hit,
       -- edge rule (all of sql/metrics): a ratio with a zero denominator is NULL (NaN in the frame)
       CAST(count(*) FILTER (WHERE o.first_correct_rank <= c.n) AS DOUBLE) / NULLIF(count(*), 0) AS recall
FROM technique_results AS o
CROSS JOIN rn_cut AS c
GROUP BY o.technique, c.n
ORDER BY o.technique, c.n
