-- name: fusion/fold_selection
-- description: The MPF selection (docs/methods.md §5) as fusion_selection rows: every query of
-- description: fusion_folds gets the techniques mpf_choice (fusion/mpf_selection) chose for its fold.
-- param: system  the system name the rows carry
-- input: fusion_folds (query_id, fold)
-- input: mpf_choice (fold, technique)  fusion/mpf_selection
SELECT $system AS system, f.query_id, c.technique
FROM fusion_folds AS f
JOIN mpf_choice AS c ON c.fold = f.fold
