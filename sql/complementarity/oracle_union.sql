-- name: complementarity/oracle_union
-- description: k-way oracle of one subset (docs/methods.md §2, beyond the thesis): the accuracy of the union
-- description: of the correct sets of the techniques in the view oracle_members (technique):
-- description: n_correct = queries at least one member gets right, oracle_accuracy = n_correct / Y
-- description: with Y = the dataset's queries answered by any member.
-- param: dataset  the dataset id
WITH o AS (
    SELECT query_id, correct FROM outcomes
    WHERE dataset = $dataset AND technique IN (SELECT technique FROM oracle_members)
),
per_query AS (
    SELECT query_id, max(CASE WHEN correct THEN 1 ELSE 0 END) AS any_correct FROM o GROUP BY query_id
)
SELECT CAST(sum(any_correct) AS BIGINT) AS n_correct,
       CAST(count(*) AS BIGINT) AS n_queries,
       CAST(sum(any_correct) AS DOUBLE) / count(*) AS oracle_accuracy
FROM per_query
