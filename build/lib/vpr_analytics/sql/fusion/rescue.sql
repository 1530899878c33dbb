-- name: fusion/rescue
-- description: Rescue analysis (thesis fig. 5.9) of a fusion: per query of the registered view
-- description: fusion_result(query_id, correct), the selected techniques of fusion_selection(query_id,
-- description: technique) and how many of them are right alone (outcomes). status: 'rescued' = every
-- description: selected technique alone is wrong but the fusion is right; 'lost' = the fusion is wrong
-- description: although some selected technique is right; 'kept' = both right; 'missed' = all wrong.
-- param: dataset  the dataset id
WITH rs_selection AS (
    SELECT DISTINCT query_id, technique FROM fusion_selection
),
rs_alone AS (
    SELECT s.query_id,
           count(*) AS n_selected,
           sum(CASE WHEN o.correct THEN 1 ELSE 0 END) AS n_selected_correct
    FROM rs_selection AS s
    JOIN outcomes AS o ON o.dataset = $dataset AND o.technique = s.technique AND o.query_id = s.query_id
    GROUP BY s.query_id
)
SELECT r.query_id,
       CAST(a.n_selected AS INTEGER) AS n_selected,
       CAST(a.n_selected_correct AS INTEGER) AS n_selected_correct,
       r.correct AS fused_correct,
       CASE WHEN r.correct AND a.n_selected_correct = 0 THEN 'rescued'
            WHEN NOT r.correct AND a.n_selected_correct > 0 THEN 'lost'
            WHEN r.correct THEN 'kept'
            ELSE 'missed' END AS status
FROM fusion_result AS r
JOIN rs_alone AS a ON r.query_id = a.query_id
ORDER BY r.query_id
