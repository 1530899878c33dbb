-- name: voting/profile
-- description: The voting profile (docs/methods.md §6): the ballot entries of voting/ballots with each
-- description: voter's confidence for the candidate, its normalised similarity (fusion/normalised, the
-- description: docs/methods.md §5 normalisation, exact under top-K storage too: min and max come from the full
-- description: vector), computed in double and stored as float32. Every float32 in [2^-10, 1] is a
-- description: multiple of 2^-33, so sums of confidences in double are exact in any order and equal
-- description: sums tie exactly. voter = 1-based position of the technique among the voters.
-- input: vote_entries (voter, technique, query_id, ref_id, rank, similarity)  voting/ballots
-- input: vote_confidence (technique, query_id, ref_id, normalised)  fusion/normalised of vote_entries
SELECT e.voter,
       e.technique,
       e.query_id,
       e.ref_id,
       e.rank,
       CAST(e.similarity AS FLOAT) AS similarity,
       CAST(c.normalised AS FLOAT) AS confidence
FROM vote_entries AS e
JOIN vote_confidence AS c ON c.technique = e.technique AND c.query_id = e.query_id AND c.ref_id = e.ref_id
