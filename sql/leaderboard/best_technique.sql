-- name: leaderboard/best_technique
-- description: The best single technique of a dataset (docs/methods.md §14): the highest accuracy
-- description: (the input technique_accuracy, e.g. metrics/accuracy), ties by technique id; with its counts.
-- input: technique_accuracy (technique, n_correct, n_queries, accuracy)
SELECT technique, n_correct, n_queries
FROM technique_accuracy
ORDER BY accuracy DESC, technique
LIMIT 1
