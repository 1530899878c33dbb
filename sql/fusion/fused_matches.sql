-- name: fusion/fused_matches
-- description: Score fusion (docs/methods.md §5) of the techniques each system selects per query in
-- description: fusion_selection(system, query_id, technique): the selected lists' normalised similarities
-- description: D^ (fusion_normalised, from fusion/normalised) are summed per ref and the match is the
-- description: argmax, ties to the lowest ref id; fused_score = max(sum) / number fused. Edge rule (one
-- description: place): each D^ is floored to a multiple of 2^-40 (about 9.1e-13) and the sum is taken over
-- description: those integers, so it is exact and independent of summation order; refs with equal sums
-- description: are ties. correct = match in GT(q).
-- description: Top-K storage: a ref missing from a technique's stored top-K counts with the lower bound
-- description: eps (its unknown D^ lies in [eps, D^ of the K-th stored value], fusion_upper). match_exact:
-- description: the winner's lower-bound sum beats every other ref's upper-bound sum (a tie only when the
-- description: rival has a higher ref id; refs stored by no fused technique must be beaten strictly), so
-- description: the match (and correct) equals the full-matrix one; score_exact: the winner is stored by
-- description: every fused technique, so fused_score is exact (otherwise a lower bound). Both are true
-- description: whenever every fused technique stores the query's whole vector.
-- param: dataset  the dataset id
-- param: eps      the floor of the normalised similarity (docs/methods.md §5: 0.001)
-- input: fusion_selection (system, query_id, technique)
-- input: fusion_normalised (system, technique, query_id, ref_id, normalised)  fusion/normalised of the lists
-- input: fusion_upper (system, technique, query_id, normalised)  fusion/normalised of truncated lists' K-th values
WITH fu_selection AS (
    SELECT DISTINCT system, query_id, technique FROM fusion_selection
),
fu_upper AS (
    SELECT system, technique, query_id, CAST(floor(normalised * 1099511627776.0) AS BIGINT) AS upper_value
    FROM fusion_upper
),
-- per system and query: how many lists are fused, the refs, and the sum of the truncated lists' upper bounds
fu_count AS (
    SELECT sel.system, sel.query_id, count(*) AS n_fused, max(st.n_refs) AS n_refs,
           sum(coalesce(u.upper_value, 0)) AS upper_all
    FROM fu_selection AS sel
    JOIN score_stats AS st ON st.dataset = $dataset AND st.query_id = sel.query_id AND st.technique = sel.technique
    LEFT JOIN fu_upper AS u ON u.system = sel.system AND u.query_id = sel.query_id AND u.technique = sel.technique
    GROUP BY sel.system, sel.query_id
),
-- one pass over the stored rows: per candidate, its stored sum, how many lists store it, and the upper
-- bounds of the truncated lists that DO store it (0 in full storage)
fu_summed AS (
    SELECT n.system, n.query_id, n.ref_id,
           sum(CAST(floor(n.normalised * 1099511627776.0) AS BIGINT)) AS stored_total,
           count(*) AS n_present,
           coalesce(sum(u.upper_value), 0) AS upper_present
    FROM fusion_normalised AS n
    LEFT JOIN fu_upper AS u ON u.system = n.system AND u.query_id = n.query_id AND u.technique = n.technique
    GROUP BY n.system, n.query_id, n.ref_id
),
fu_bounds AS (
    SELECT s.system, s.query_id, s.ref_id, s.n_present, c.upper_all > 0 AS bounded,
           s.stored_total + (c.n_fused - s.n_present) * CAST(floor($eps * 1099511627776.0) AS BIGINT) AS lower_total,
           s.stored_total + c.upper_all - s.upper_present AS upper_total
    FROM fu_summed AS s
    JOIN fu_count AS c ON s.system = c.system AND s.query_id = c.query_id
),
fu_match AS (
    SELECT system, query_id,
           max_by(ref_id, (lower_total, -ref_id)) AS fused_ref_id,
           max(lower_total) AS total,
           max_by(n_present, (lower_total, -ref_id)) AS winner_present,
           count(*) AS n_candidates,
           bool_or(bounded) AS bounded
    FROM fu_bounds
    GROUP BY system, query_id
),
-- only queries with a truncated list can be inexact (every D^ >= eps, so upper_all > 0 there)
fu_rivals AS (
    SELECT m.system, m.query_id,
           sum(CASE WHEN b.ref_id <> m.fused_ref_id
                     AND (b.upper_total > m.total OR (b.upper_total = m.total AND b.ref_id < m.fused_ref_id))
                    THEN 1 ELSE 0 END) AS n_rivals
    FROM fu_match AS m
    JOIN fu_bounds AS b ON b.system = m.system AND b.query_id = m.query_id
    WHERE m.bounded AND b.bounded
    GROUP BY m.system, m.query_id
)
SELECT m.system,
       m.query_id,
       CAST(m.fused_ref_id AS INTEGER) AS fused_ref_id,
       CAST(m.total AS DOUBLE) / 1099511627776.0 / c.n_fused AS fused_score,
       CAST(c.n_fused AS INTEGER) AS n_fused,
       gt.ref_id IS NOT NULL AS correct,
       NOT m.bounded OR (coalesce(r.n_rivals, 0) = 0 AND (m.n_candidates = c.n_refs OR c.upper_all < m.total))
           AS match_exact,
       NOT m.bounded OR m.winner_present = c.n_fused AS score_exact
FROM fu_match AS m
JOIN fu_count AS c ON m.system = c.system AND m.query_id = c.query_id
LEFT JOIN fu_rivals AS r ON m.system = r.system AND m.query_id = r.query_id
LEFT JOIN ground_truth AS gt
  ON gt.dataset = $dataset AND gt.query_id = m.query_id AND gt.ref_id = m.fused_ref_id
ORDER BY m.system, m.query_id
