-- name: complementarity/oracle_matrix
-- description: Oracle support (docs/methods.md §2, beyond the thesis): the queries x techniques outcome matrix
-- description: of a dataset in long form (query_id, technique, correct), ordered query-major, for
-- description: pivoting into a boolean matrix whose column unions give k-way oracle accuracies.
-- param: dataset  the dataset id
SELECT query_id, technique, correct
FROM outcomes
WHERE dataset = $dataset
ORDER BY query_id, technique
