-- name: fusion/list_scores
-- description: The stored similarities of every (technique, query) list each system of fusion_selection
-- description: selects, with the list's lo = min and hi = max similarity over the full vector
-- description: (score_stats): the rows fusion/normalised normalises.
-- param: dataset  the dataset id
-- input: fusion_selection (system, query_id, technique)
WITH ls_lists AS (
    SELECT sel.system, sel.query_id, sel.technique,
           CAST(st.min_similarity AS DOUBLE) AS lo, CAST(st.max_similarity AS DOUBLE) AS hi
    FROM (SELECT DISTINCT system, query_id, technique FROM fusion_selection) AS sel
    JOIN score_stats AS st ON st.dataset = $dataset AND st.query_id = sel.query_id AND st.technique = sel.technique
)
SELECT l.system, s.technique, s.query_id, s.ref_id, s.similarity, l.lo, l.hi
FROM scores AS s
JOIN ls_lists AS l ON s.query_id = l.query_id AND s.technique = l.technique
WHERE s.dataset = $dataset
