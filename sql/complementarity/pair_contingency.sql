-- name: complementarity/pair_contingency
-- description: The 2x2 table of every ordered pair (primary A, secondary B) of distinct techniques
-- description: of a dataset (docs/methods.md §2), over the queries both answered: X = both correct
-- description: (both_correct), W = A right & B wrong (primary_only), T = A wrong & B right
-- description: (secondary_only), F = both wrong (both_wrong), Y = X + W + T + F (n_queries).
-- param: dataset  the dataset id
WITH o AS (
    SELECT technique, query_id, correct FROM outcomes WHERE dataset = $dataset
)
SELECT $dataset AS dataset,
       a.technique AS "primary",
       b.technique AS secondary,
       CAST(count(*) FILTER (WHERE a.correct AND b.correct) AS BIGINT) AS both_correct,
       CAST(count(*) FILTER (WHERE a.correct AND NOT b.correct) AS BIGINT) AS primary_only,
       CAST(count(*) FILTER (WHERE NOT a.correct AND b.correct) AS BIGINT) AS secondary_only,
       CAST(count(*) FILTER (WHERE NOT a.correct AND NOT b.correct) AS BIGINT) AS both_wrong,
       CAST(count(*) AS BIGINT) AS n_queries
FROM o AS a
JOIN o AS b ON a.query_id = b.query_id AND a.technique <> b.technique
GROUP BY a.technique, b.technique
ORDER BY a.technique, b.technique
