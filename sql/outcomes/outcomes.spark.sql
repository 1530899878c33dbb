-- name: outcomes/outcomes
-- description: Per technique and query (docs/methods.md §0): top-1 match m(q) = argmax_r S[q, r] with ties to
-- description: the lowest ref id, its score, the runner-up score (max over the other refs, so a tie
-- description: repeats the top-1 score), correct = m(q) in GT(q), and the 1-based rank of the
-- description: best-ranked GT ref in the order (similarity desc, ref_id asc); null for empty GT.
-- param: dataset  the dataset id
-- override: Spark SQL, run as written: Spark has no max(x, n) (the n largest values), so the
-- override: top-1 and the best GT ref come first and a second pass over the scores counts the runner-up
-- override: and the refs above the best GT ref: the same columns as outcomes.sql, which does it in one
-- override: aggregate pass. tests/test_sql_inputs.py runs this file, transpiled back to DuckDB, against
-- override: outcomes.sql on random lakes; the parity suite runs it on Spark.
WITH s AS (
  SELECT
    technique,
    query_id,
    ref_id,
    similarity
  FROM scores
  WHERE
    dataset = $dataset
), top1 AS (
  SELECT
    technique,
    query_id,
    MAX_BY(ref_id, (similarity, -ref_id)) AS top1_ref_id,
    MAX(similarity) AS top1_score
  FROM s
  GROUP BY
    technique,
    query_id
), best_gt AS (
  SELECT
    s.technique,
    s.query_id,
    MAX_BY(s.ref_id, (s.similarity, -s.ref_id)) AS gt_ref_id,
    MAX(s.similarity) AS gt_similarity
  FROM s
  JOIN ground_truth AS g
    ON g.dataset = $dataset AND s.query_id = g.query_id AND s.ref_id = g.ref_id
  GROUP BY
    s.technique,
    s.query_id
), per_query AS (
  SELECT
    t.technique,
    t.query_id,
    t.top1_ref_id,
    t.top1_score,
    b.gt_ref_id,
    b.gt_similarity
  FROM top1 AS t
  LEFT JOIN best_gt AS b
    ON t.technique = b.technique AND t.query_id = b.query_id
), second_pass AS (
  SELECT
    p.technique,
    p.query_id,
    MAX(s.similarity) FILTER(WHERE
      s.ref_id <> p.top1_ref_id) AS top2_score,
    COUNT(*) FILTER(WHERE
      s.similarity > p.gt_similarity
      OR (
        s.similarity = p.gt_similarity AND s.ref_id < p.gt_ref_id
      )) AS n_above_gt
  FROM per_query AS p
  JOIN s
    ON s.technique = p.technique AND s.query_id = p.query_id
  GROUP BY
    p.technique,
    p.query_id
)
SELECT
  $dataset AS dataset,
  p.technique,
  p.query_id,
  p.top1_ref_id,
  p.top1_score,
  sp.top2_score,
  COALESCE(p.gt_ref_id = p.top1_ref_id, FALSE) AS correct,
  CAST(CASE WHEN p.gt_ref_id IS NULL THEN NULL ELSE 1 + sp.n_above_gt END AS INT) AS first_correct_rank
FROM per_query AS p
JOIN second_pass AS sp
  ON p.technique = sp.technique AND p.query_id = sp.query_id
ORDER BY
  p.technique NULLS LAST,
  p.query_id NULLS LAST
