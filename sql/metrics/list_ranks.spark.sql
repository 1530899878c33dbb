-- name: metrics/list_ranks
-- description: One aggregate pass over a dataset's stored scores (docs/methods.md §0, §1): per list
-- description: (technique, query) and stored GT ref (gt_scores), gt_rank = 1 + the refs ranked above it
-- description: in the order (similarity desc, ref_id asc); per list the top-1 match (ties to the lowest
-- description: ref id), its score and the runner-up score. A list with no stored GT ref has one row.
-- param: dataset  the dataset id
-- input: gt_scores (technique, query_id, ref_id, similarity)  metrics/gt_scores
-- override: Spark SQL, run as written: Spark has no max(x, n) (the n largest values), so the top-1
-- override: comes from a first pass and the runner-up (max over the other refs) from the second, which
-- override: also counts the refs above each GT ref: the same columns and values as list_ranks.sql.
-- override: tests/test_sql_inputs.py runs this file, transpiled back to DuckDB, against list_ranks.sql
-- override: on random lakes; the parity suite runs it on Spark.
WITH lr_top AS (
  SELECT technique, query_id, MAX_BY(ref_id, (similarity, -ref_id)) AS top1_ref_id, MAX(similarity) AS top1_score
  FROM scores
  WHERE dataset = $dataset
  GROUP BY technique, query_id
), lr_pass AS (
  SELECT s.technique, s.query_id, g.ref_id AS gt_ref_id, t.top1_ref_id, t.top1_score,
         MAX(s.similarity) FILTER (WHERE s.ref_id <> t.top1_ref_id) AS top2_score,
         COUNT(*) FILTER (WHERE s.similarity > g.similarity
                             OR (s.similarity = g.similarity AND s.ref_id < g.ref_id)) AS n_above
  FROM scores AS s
  JOIN lr_top AS t ON t.technique = s.technique AND t.query_id = s.query_id
  LEFT JOIN gt_scores AS g ON g.technique = s.technique AND g.query_id = s.query_id
  WHERE s.dataset = $dataset
  GROUP BY s.technique, s.query_id, g.ref_id, t.top1_ref_id, t.top1_score
)
SELECT technique,
       query_id,
       gt_ref_id,
       CAST(CASE WHEN gt_ref_id IS NULL THEN NULL ELSE 1 + n_above END AS INT) AS gt_rank,
       top1_ref_id,
       top1_score,
       top2_score
FROM lr_pass
