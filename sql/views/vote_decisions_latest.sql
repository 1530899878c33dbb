-- name: views/vote_decisions_latest
-- description: vote_decisions of the latest run of each (dataset, scheme), as vote_summary_latest:
-- description: one row per dataset, scheme and query.
SELECT d.*
FROM vote_decisions AS d
JOIN vote_summary_latest AS s ON s.dataset = d.dataset AND s.run = d.run AND s.scheme = d.scheme
