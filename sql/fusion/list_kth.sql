-- name: fusion/list_kth
-- description: Top-K storage (docs/methods.md §5): the K-th stored similarity of every list a system of
-- description: fusion_selection selects that is stored truncated (n_stored < n_refs), as a row with
-- description: ref_id -1 and the list's lo and hi: normalised (fusion/normalised), it is the upper bound of
-- description: every ref the list left out, whose lower bound is eps. No row in full storage.
-- param: dataset  the dataset id
-- input: fusion_selection (system, query_id, technique)
SELECT sel.system, st.technique, st.query_id, -1 AS ref_id, st.kth_similarity AS similarity,
       CAST(st.min_similarity AS DOUBLE) AS lo, CAST(st.max_similarity AS DOUBLE) AS hi
FROM (SELECT DISTINCT system, query_id, technique FROM fusion_selection) AS sel
JOIN score_stats AS st ON st.query_id = sel.query_id AND st.technique = sel.technique
WHERE st.dataset = $dataset AND st.n_stored < st.n_refs
