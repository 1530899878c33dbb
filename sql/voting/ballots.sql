-- name: voting/ballots
-- description: The voting profile of a dataset (docs/methods.md §6): voters are the techniques given, candidates
-- description: the refs on any voter's top-K ballot. One row per (voter, query, candidate) with
-- description: rank = 0-based position on the voter's ballot (similarity desc, ties lowest ref id),
-- description: null when the candidate is not on that ballot (it then ranks below every candidate
-- description: on it), and confidence = the voter's docs/methods.md §5 normalised similarity
-- description: max((S - min S) / (max S - min S) - 0.001, 0.001) with min/max over the query's full
-- description: similarity vector, from score_stats (exact under top-K storage too; a constant vector
-- description: gives 0.001). Top-K storage (ingest --top-k, at least the ballot depth): ballots are
-- description: exact; a candidate outside a voter's stored refs has no row here (voting/candidates
-- description: counts it with the lower bound 0.001). Confidence is computed in double and
-- description: stored as float32: every float32 in [2^-10, 1] is a multiple of 2^-33, so sums of
-- description: confidences in double are exact in any order and equal sums tie exactly.
-- description: voter = 1-based position of the technique in $techniques.
-- param: dataset     the dataset id
-- param: techniques  list of technique ids, the voters
-- param: top_k       ballot depth K (>= 1)
WITH s AS (
    SELECT CAST(list_position($techniques, technique) AS INTEGER) AS voter,
           query_id, ref_id, CAST(similarity AS DOUBLE) AS similarity
    FROM scores
    WHERE dataset = $dataset AND list_contains($techniques, technique)
),
per_list AS (
    -- max(x, n) (DuckDB: the n largest values) gives the K-th largest similarity, so that only the
    -- rows at or above it are sorted; a portable fallback is the window of `ranked` over all of s
    SELECT voter, query_id, list_min(max(similarity, $top_k)) AS kth_similarity
    FROM s
    GROUP BY voter, query_id
),
span AS (
    SELECT CAST(list_position($techniques, technique) AS INTEGER) AS voter, query_id,
           CAST(min_similarity AS DOUBLE) AS sim_min, CAST(max_similarity AS DOUBLE) AS sim_max
    FROM score_stats
    WHERE dataset = $dataset AND list_contains($techniques, technique)
),
top AS (
    SELECT s.voter, s.query_id, s.ref_id, s.similarity
    FROM s JOIN per_list AS p ON s.voter = p.voter AND s.query_id = p.query_id
    WHERE s.similarity >= p.kth_similarity
),
ranked AS (
    SELECT voter, query_id, ref_id,
           row_number() OVER (PARTITION BY voter, query_id ORDER BY similarity DESC, ref_id ASC) - 1 AS position
    FROM top
),
ballot AS (
    SELECT voter, query_id, ref_id, position FROM ranked WHERE position < $top_k
),
candidates AS (
    SELECT DISTINCT query_id, ref_id FROM ballot
),
profile AS (
    SELECT s.voter, s.query_id, s.ref_id, s.similarity
    FROM s JOIN candidates AS c ON s.query_id = c.query_id AND s.ref_id = c.ref_id
)
SELECT pr.voter,
       list_extract($techniques, pr.voter) AS technique,
       pr.query_id,
       pr.ref_id,
       CAST(b.position AS INTEGER) AS rank,
       CAST(pr.similarity AS FLOAT) AS similarity,
       CAST(CASE WHEN p.sim_max > p.sim_min
                 THEN greatest((pr.similarity - p.sim_min) / (p.sim_max - p.sim_min) - 0.001, 0.001)
                 ELSE 0.001 END AS FLOAT) AS confidence
FROM profile AS pr
JOIN span AS p ON pr.voter = p.voter AND pr.query_id = p.query_id
LEFT JOIN ballot AS b ON pr.voter = b.voter AND pr.query_id = b.query_id AND pr.ref_id = b.ref_id
