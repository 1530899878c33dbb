-- name: voting/ballot_cut
-- description: Where each voter's top-K ballot ends (docs/methods.md §6): per voter of vote_voters and
-- description: query, kth_similarity = the K-th largest stored similarity (duplicates counted; all of
-- description: them when fewer than K are stored). The rows at or above it are the only ones
-- description: voting/ballots has to sort. max(x, n) (DuckDB: the n largest values) is a heap, not a sort.
-- param: dataset  the dataset id
-- param: top_k    ballot depth K (>= 1)
-- input: vote_voters (voter, technique)  the voters: 1-based position and technique id
SELECT v.voter, s.query_id, list_min(max(s.similarity, $top_k)) AS kth_similarity
FROM scores AS s
JOIN vote_voters AS v ON v.technique = s.technique
WHERE s.dataset = $dataset
GROUP BY v.voter, s.query_id
