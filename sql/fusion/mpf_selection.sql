-- name: fusion/mpf_selection
-- description: Multi-process fusion baseline (docs/methods.md §5): for each held-out fold f of
-- description: fusion_folds(query_id, fold), the $size techniques of fusion_candidates(technique) with
-- description: the best accuracy on the training queries (every fold but f); ties -> technique id
-- description: ascending. Accuracy is compared as counts of correct training queries (the training set
-- description: is the same for every technique of a fold), so float rounding never decides a tie.
-- param: dataset  the dataset id
-- param: size     how many techniques to fuse (the thesis: 3)
-- input: fusion_folds (query_id, fold)  the fold of every query
-- input: fusion_candidates (technique)  the techniques MPF may choose
WITH mp_outcomes AS (
    SELECT o.technique, o.query_id, o.correct, f.fold
    FROM outcomes AS o
    JOIN fusion_folds AS f ON o.query_id = f.query_id
    JOIN fusion_candidates AS c ON o.technique = c.technique
    WHERE o.dataset = $dataset
),
mp_folds AS (
    SELECT DISTINCT fold FROM fusion_folds
),
mp_training AS (
    SELECT h.fold, o.technique,
           count(*) AS train_n_queries,
           sum(CASE WHEN o.correct THEN 1 ELSE 0 END) AS train_n_correct
    FROM mp_folds AS h
    JOIN mp_outcomes AS o ON o.fold <> h.fold
    GROUP BY h.fold, o.technique
),
mp_ranked AS (
    SELECT fold, technique, train_n_queries, train_n_correct,
           row_number() OVER (PARTITION BY fold ORDER BY train_n_correct DESC, technique ASC) AS rank
    FROM mp_training
)
SELECT CAST(fold AS INTEGER) AS fold,
       technique,
       CAST(rank AS INTEGER) AS rank,
       CAST(train_n_correct AS INTEGER) AS train_n_correct,
       CAST(train_n_queries AS INTEGER) AS train_n_queries,
       CAST(train_n_correct AS DOUBLE) / train_n_queries AS train_accuracy
FROM mp_ranked
WHERE rank <= $size
ORDER BY fold, rank
