-- name: fusion/fused_matches
-- description: Score fusion (docs/methods.md §5) of the techniques selected per query in the registered view
-- description: fusion_selection(query_id, technique): each selected technique's similarity vector
-- description: over all refs is min-max normalised, D^ = max((D - min D) / (max D - min D) - eps, eps)
-- description: (a constant vector becomes eps everywhere); the normalised vectors are summed and the
-- description: match is the argmax, ties to the lowest ref id; fused_score = max(sum) / number fused.
-- description: min D and max D come from score_stats (the full vector), so stored values are exact in
-- description: top-K storage too. Edge rule (one place): each D^ is floored to a multiple of 2^-40
-- description: (about 9.1e-13) and the sum is taken over those integers, so it is exact and
-- description: independent of summation order; refs with equal sums are ties. correct = match in GT(q).
-- description: Top-K storage: a ref missing from a technique's stored top-K counts with the lower
-- description: bound eps (its unknown D^ lies in [eps, D^ of the K-th stored value]). match_exact: the
-- description: winner's lower-bound sum beats every other ref's upper-bound sum (a tie only when the
-- description: rival has a higher ref id; refs stored by no fused technique must be beaten strictly), so
-- description: the match (and correct) equals the full-matrix one; score_exact: the winner is stored by
-- description: every fused technique, so fused_score is exact (otherwise a lower bound). Both are true
-- description: whenever every fused technique stores the query's whole vector.
-- param: dataset  the dataset id
-- param: eps      the floor of the normalised similarity (docs/methods.md §5: 0.001)
WITH fu_selection AS (
    SELECT DISTINCT query_id, technique FROM fusion_selection
),
fu_span AS (
    SELECT st.query_id, st.technique,
           CAST(st.min_similarity AS DOUBLE) AS lo,
           CAST(st.max_similarity AS DOUBLE) AS hi,
           CAST(st.kth_similarity AS DOUBLE) AS kth,
           st.n_stored < st.n_refs AS truncated,
           st.n_refs
    FROM score_stats AS st
    JOIN fu_selection AS sel ON st.query_id = sel.query_id AND st.technique = sel.technique
    WHERE st.dataset = $dataset
),
-- the stored rows, plus (ref_id -1) the K-th stored value of each truncated vector: its D^ is the
-- upper bound of every ref the technique left out
fu_points AS (
    SELECT s.query_id, s.technique, s.ref_id, CAST(s.similarity AS DOUBLE) AS similarity
    FROM scores AS s
    JOIN fu_selection AS sel ON s.query_id = sel.query_id AND s.technique = sel.technique
    WHERE s.dataset = $dataset
    UNION ALL
    SELECT query_id, technique, -1 AS ref_id, kth AS similarity FROM fu_span WHERE truncated
),
fu_normalised AS (
    SELECT p.query_id, p.technique, p.ref_id, sp.truncated,
           CAST(floor(CASE WHEN sp.hi > sp.lo
                           THEN greatest((p.similarity - sp.lo) / (sp.hi - sp.lo) - $eps, $eps)
                           ELSE $eps END * 1099511627776.0) AS BIGINT) AS value
    FROM fu_points AS p
    JOIN fu_span AS sp ON p.query_id = sp.query_id AND p.technique = sp.technique
),
fu_upper AS (
    SELECT query_id, technique, value AS upper_value FROM fu_normalised WHERE ref_id < 0
),
fu_count AS (
    SELECT sp.query_id, count(*) AS n_fused, max(sp.n_refs) AS n_refs,
           sum(coalesce(u.upper_value, 0)) AS upper_all
    FROM fu_span AS sp
    LEFT JOIN fu_upper AS u ON sp.query_id = u.query_id AND sp.technique = u.technique
    GROUP BY sp.query_id
),
fu_summed AS (
    SELECT query_id, ref_id, sum(value) AS stored_total, count(*) AS n_present
    FROM fu_normalised WHERE ref_id >= 0 GROUP BY query_id, ref_id
),
-- per candidate, the upper bounds of the truncated techniques that DO store it (empty in full mode)
fu_present_upper AS (
    SELECT n.query_id, n.ref_id, sum(u.upper_value) AS upper_present
    FROM fu_normalised AS n
    JOIN fu_upper AS u ON n.query_id = u.query_id AND n.technique = u.technique
    WHERE n.truncated AND n.ref_id >= 0
    GROUP BY n.query_id, n.ref_id
),
fu_bounds AS (
    SELECT s.query_id, s.ref_id, s.n_present, c.upper_all > 0 AS bounded,
           s.stored_total + (c.n_fused - s.n_present) * CAST(floor($eps * 1099511627776.0) AS BIGINT) AS lower_total,
           s.stored_total + c.upper_all - coalesce(pu.upper_present, 0) AS upper_total
    FROM fu_summed AS s
    JOIN fu_count AS c ON s.query_id = c.query_id
    LEFT JOIN fu_present_upper AS pu ON s.query_id = pu.query_id AND s.ref_id = pu.ref_id
),
fu_best AS (
    SELECT query_id, max(lower_total) AS total FROM fu_bounds GROUP BY query_id
),
fu_match AS (
    SELECT b.query_id, min(b.ref_id) AS fused_ref_id, max(b.lower_total) AS total
    FROM fu_bounds AS b JOIN fu_best AS m ON b.query_id = m.query_id AND b.lower_total = m.total
    GROUP BY b.query_id
),
-- only queries with a truncated vector can be inexact (every D^ >= eps, so upper_all > 0 there)
fu_rivals AS (
    SELECT m.query_id,
           count(*) AS n_candidates,
           sum(CASE WHEN b.ref_id <> m.fused_ref_id
                     AND (b.upper_total > m.total OR (b.upper_total = m.total AND b.ref_id < m.fused_ref_id))
                    THEN 1 ELSE 0 END) AS n_rivals,
           max(CASE WHEN b.ref_id = m.fused_ref_id THEN b.n_present END) AS winner_present
    FROM fu_match AS m JOIN fu_bounds AS b ON b.query_id = m.query_id
    WHERE b.bounded
    GROUP BY m.query_id
)
SELECT m.query_id,
       CAST(m.fused_ref_id AS INTEGER) AS fused_ref_id,
       CAST(m.total AS DOUBLE) / 1099511627776.0 / c.n_fused AS fused_score,
       CAST(c.n_fused AS INTEGER) AS n_fused,
       gt.ref_id IS NOT NULL AS correct,
       coalesce(r.n_rivals = 0 AND (r.n_candidates = c.n_refs OR c.upper_all < m.total), true) AS match_exact,
       coalesce(r.winner_present = c.n_fused, true) AS score_exact
FROM fu_match AS m
JOIN fu_count AS c ON m.query_id = c.query_id
LEFT JOIN fu_rivals AS r ON m.query_id = r.query_id
LEFT JOIN ground_truth AS gt
  ON gt.dataset = $dataset AND gt.query_id = m.query_id AND gt.ref_id = m.fused_ref_id
ORDER BY m.query_id
