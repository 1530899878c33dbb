-- name: voting/ballot_cut
-- description: Where each voter's top-K ballot ends (docs/methods.md §6): per voter of vote_voters and
-- description: query, kth_similarity = the K-th largest stored similarity (duplicates counted; all of
-- description: them when fewer than K are stored).
-- param: dataset  the dataset id
-- param: top_k    ballot depth K (>= 1)
-- input: vote_voters (voter, technique)  the voters: 1-based position and technique id
-- override: Spark SQL: Spark has no max(x, n) (the n largest values), so the K-th largest is the
-- override: smallest of the first K rows of each list in (similarity desc, ref_id asc): the same
-- override: value. tests/test_sql_inputs.py runs this file, transpiled back to DuckDB, against
-- override: ballot_cut.sql on random lakes; the parity suite runs it on Spark.
WITH bc_ranked AS (
    SELECT v.voter, s.query_id, s.similarity,
           row_number() OVER (PARTITION BY v.voter, s.query_id ORDER BY s.similarity DESC, s.ref_id ASC) AS position
    FROM scores AS s
    JOIN vote_voters AS v ON v.technique = s.technique
    WHERE s.dataset = $dataset
)
SELECT voter, query_id, min(similarity) AS kth_similarity
FROM bc_ranked
WHERE position <= $top_k
GROUP BY voter, query_id
