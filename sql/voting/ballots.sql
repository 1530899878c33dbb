-- name: voting/ballots
-- description: The ballot entries of a dataset's voting profile (docs/methods.md §6): voters are
-- description: vote_voters, candidates the refs on any voter's top-K ballot. One row per (voter, query,
-- description: candidate) with rank = 0-based position on the voter's ballot (similarity desc, ties
-- description: lowest ref id), null when the candidate is not on that ballot (it then ranks below
-- description: every candidate on it), the voter's similarity and its list's lo = min and hi = max
-- description: similarity over the full vector (score_stats), from which fusion/normalised gives the
-- description: confidence (system = the voter's technique, for fusion/normalised). Only the rows at or
-- description: above each list's cut (vote_cut, voting/ballot_cut) are sorted. Top-K storage (ingest
-- description: --top-k, at least the ballot depth): ballots are exact; a candidate outside a voter's
-- description: stored refs has no row here (voting/candidates counts it with the lower bound eps).
-- param: dataset  the dataset id
-- param: top_k    ballot depth K (>= 1)
-- input: vote_voters (voter, technique)  the voters: 1-based position and technique id
-- input: vote_cut (voter, query_id, kth_similarity)  voting/ballot_cut
WITH vb_top AS (
    SELECT v.voter, s.query_id, s.ref_id, s.similarity
    FROM scores AS s
    JOIN vote_voters AS v ON v.technique = s.technique
    JOIN vote_cut AS c ON c.voter = v.voter AND c.query_id = s.query_id
    WHERE s.dataset = $dataset AND s.similarity >= c.kth_similarity
),
vb_ranked AS (
    SELECT voter, query_id, ref_id,
           row_number() OVER (PARTITION BY voter, query_id ORDER BY similarity DESC, ref_id ASC) - 1 AS position
    FROM vb_top
),
vb_ballot AS (
    SELECT voter, query_id, ref_id, position FROM vb_ranked WHERE position < $top_k
),
vb_candidates AS (
    SELECT DISTINCT query_id, ref_id FROM vb_ballot
),
vb_profile AS (
    SELECT v.voter, v.technique, s.query_id, s.ref_id, s.similarity
    FROM scores AS s
    JOIN vote_voters AS v ON v.technique = s.technique
    JOIN vb_candidates AS c ON c.query_id = s.query_id AND c.ref_id = s.ref_id
    WHERE s.dataset = $dataset
)
SELECT p.voter,
       p.technique,
       p.technique AS system,
       p.query_id,
       p.ref_id,
       CAST(b.position AS INTEGER) AS rank,
       p.similarity,
       CAST(st.min_similarity AS DOUBLE) AS lo,
       CAST(st.max_similarity AS DOUBLE) AS hi
FROM vb_profile AS p
JOIN score_stats AS st ON st.dataset = $dataset AND st.technique = p.technique AND st.query_id = p.query_id
LEFT JOIN vb_ballot AS b ON b.voter = p.voter AND b.query_id = p.query_id AND b.ref_id = p.ref_id
