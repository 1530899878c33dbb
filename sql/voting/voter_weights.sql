-- name: voting/voter_weights
-- description: Voter weights of the weighted schemes (beyond the thesis, docs/methods.md §6): a query
-- description: of fold f is decided with weights from the other folds, weight = the number of those
-- description: training queries the voter gets right (its training accuracy times the training size,
-- description: the same for every voter of a fold, so weighted tallies order as accuracy-weighted ones
-- description: and stay exact integers); training_accuracy = weight / training queries.
-- param: dataset  the dataset id
-- input: vote_voters (voter, technique)  the voters: 1-based position and technique id
-- input: vote_folds (query_id, fold)  the fold of every query
WITH vw_fold AS (
    SELECT v.voter, f.fold,
           sum(CASE WHEN o.correct THEN 1 ELSE 0 END) AS fold_correct,
           count(*) AS fold_size
    FROM outcomes AS o
    JOIN vote_voters AS v ON v.technique = o.technique
    JOIN vote_folds AS f ON f.query_id = o.query_id
    WHERE o.dataset = $dataset
    GROUP BY v.voter, f.fold
),
vw_training AS (
    SELECT voter, fold,
           sum(fold_correct) OVER (PARTITION BY voter) - fold_correct AS weight,
           sum(fold_size) OVER (PARTITION BY voter) - fold_size AS training_size
    FROM vw_fold
)
SELECT t.voter,
       f.query_id,
       CAST(t.weight AS BIGINT) AS weight,
       CAST(t.weight AS DOUBLE) / t.training_size AS training_accuracy
FROM vote_folds AS f
JOIN vw_training AS t ON t.fold = f.fold
ORDER BY t.voter, f.query_id
