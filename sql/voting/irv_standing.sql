-- name: voting/irv_standing
-- description: Instant runoff (docs/methods.md §6): the ballot entries of the candidates still standing
-- description: after a round: those of vote_irv whose candidate irv_status (voting/irv_round) marks
-- description: 'continuing'. A query decided ('won') or whose every entry is gone drops out.
-- input: vote_irv (voter, query_id, ref_id, rank)  the entries standing before the round
-- input: irv_status (query_id, ref_id, status)  voting/irv_round over vote_irv
SELECT b.voter, b.query_id, b.ref_id, b.rank
FROM vote_irv AS b
JOIN irv_status AS s ON s.query_id = b.query_id AND s.ref_id = b.ref_id
WHERE s.status = 'continuing'
