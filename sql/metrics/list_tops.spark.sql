-- name: metrics/list_tops
-- description: The head of every list (technique, query) of a dataset (docs/methods.md §0): the top-1 match
-- description: (ties to the lowest ref id), its score and the runner-up score (the largest similarity
-- description: of the other refs; null when R = 1).
-- param: dataset  the dataset id
-- override: Spark SQL, run as written: Spark has no max(x, n) (the n largest values), so the top-1
-- override: comes from a first pass over the scores and the runner-up from a second (the largest
-- override: similarity of the other refs): the same values as list_tops.sql's one pass.
-- override: tests/test_sql_inputs.py runs this file, transpiled back to DuckDB, against list_tops.sql
-- override: on random lakes; the parity suite runs it on Spark.
WITH lt_top AS (
  SELECT technique, query_id, MAX_BY(ref_id, (similarity, -ref_id)) AS top1_ref_id, MAX(similarity) AS top1_score
  FROM scores
  WHERE dataset = $dataset
  GROUP BY technique, query_id
)
SELECT t.technique,
       t.query_id,
       t.top1_ref_id,
       t.top1_score,
       MAX(s.similarity) FILTER (WHERE s.ref_id <> t.top1_ref_id) AS top2_score
FROM lt_top AS t
JOIN scores AS s ON s.technique = t.technique AND s.query_id = t.query_id
WHERE s.dataset = $dataset
GROUP BY t.technique, t.query_id, t.top1_ref_id, t.top1_score
