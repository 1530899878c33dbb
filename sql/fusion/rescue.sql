-- name: fusion/rescue
-- description: Rescue analysis (thesis fig. 5.9) of a fusion: per system and query of fusion_result
-- description: (the fused answer), the techniques the system selects for it in fusion_selection and how
-- description: many of them are right alone (outcomes). status: 'rescued' = every selected technique
-- description: alone is wrong but the fusion is right; 'lost' = the fusion is wrong although some
-- description: selected technique is right; 'kept' = both right; 'missed' = all wrong.
-- param: dataset  the dataset id
-- input: fusion_selection (system, query_id, technique)
-- input: fusion_result (system, query_id, correct)  fusion/fused_matches
WITH rs_selection AS (
    SELECT DISTINCT system, query_id, technique FROM fusion_selection
),
rs_alone AS (
    SELECT s.system, s.query_id,
           count(*) AS n_selected,
           sum(CASE WHEN o.correct THEN 1 ELSE 0 END) AS n_selected_correct
    FROM rs_selection AS s
    JOIN outcomes AS o ON o.dataset = $dataset AND o.technique = s.technique AND o.query_id = s.query_id
    GROUP BY s.system, s.query_id
)
SELECT r.system,
       r.query_id,
       CAST(a.n_selected AS INTEGER) AS n_selected,
       CAST(a.n_selected_correct AS INTEGER) AS n_selected_correct,
       r.correct AS fused_correct,
       CASE WHEN r.correct AND a.n_selected_correct = 0 THEN 'rescued'
            WHEN NOT r.correct AND a.n_selected_correct > 0 THEN 'lost'
            WHEN r.correct THEN 'kept'
            ELSE 'missed' END AS status
FROM fusion_result AS r
JOIN rs_alone AS a ON r.system = a.system AND r.query_id = a.query_id
ORDER BY r.system, r.query_id
