-- name: fusion/fused_matches
-- description: Score fusion (SPEC 5) of the techniques selected per query in the registered view
-- description: fusion_selection(query_id, technique): each selected technique's similarity vector
-- description: over all refs is min-max normalised, D^ = max((D - min D) / (max D - min D) - eps, eps)
-- description: (a constant vector becomes eps everywhere); the normalised vectors are summed and the
-- description: match is the argmax, ties to the lowest ref id; fused_score = max(sum) / number fused.
-- description: Edge rule (one place): each D^ is floored to a multiple of 2^-40 (about 9.1e-13) and
-- description: the sum is taken over those integers, so it is exact and independent of summation
-- description: order; refs with equal sums are ties. correct = fused match in GT(q).
-- param: dataset  the dataset id
-- param: eps      the floor of the normalised similarity (SPEC 5: 0.001)
WITH fu_selection AS (
    SELECT DISTINCT query_id, technique FROM fusion_selection
),
fu_scores AS (
    SELECT s.query_id, s.technique, s.ref_id, CAST(s.similarity AS DOUBLE) AS similarity
    FROM scores AS s
    JOIN fu_selection AS sel ON s.query_id = sel.query_id AND s.technique = sel.technique
    WHERE s.dataset = $dataset
),
fu_span AS (
    SELECT query_id, technique, min(similarity) AS lo, max(similarity) AS hi
    FROM fu_scores GROUP BY query_id, technique
),
fu_normalised AS (
    SELECT f.query_id, f.ref_id,
           CASE WHEN sp.hi > sp.lo
                THEN greatest((f.similarity - sp.lo) / (sp.hi - sp.lo) - $eps, $eps)
                ELSE $eps END AS value
    FROM fu_scores AS f
    JOIN fu_span AS sp ON f.query_id = sp.query_id AND f.technique = sp.technique
),
fu_summed AS (
    SELECT query_id, ref_id, sum(CAST(floor(value * 1099511627776.0) AS BIGINT)) AS total
    FROM fu_normalised GROUP BY query_id, ref_id
),
fu_best AS (
    SELECT query_id, max(total) AS total FROM fu_summed GROUP BY query_id
),
fu_match AS (
    SELECT s.query_id, min(s.ref_id) AS fused_ref_id, max(s.total) AS total
    FROM fu_summed AS s JOIN fu_best AS b ON s.query_id = b.query_id AND s.total = b.total
    GROUP BY s.query_id
),
fu_count AS (
    SELECT query_id, count(*) AS n_fused FROM fu_selection GROUP BY query_id
)
SELECT m.query_id,
       CAST(m.fused_ref_id AS INTEGER) AS fused_ref_id,
       CAST(m.total AS DOUBLE) / 1099511627776.0 / c.n_fused AS fused_score,
       CAST(c.n_fused AS INTEGER) AS n_fused,
       gt.ref_id IS NOT NULL AS correct
FROM fu_match AS m
JOIN fu_count AS c ON m.query_id = c.query_id
LEFT JOIN ground_truth AS gt
  ON gt.dataset = $dataset AND gt.query_id = m.query_id AND gt.ref_id = m.fused_ref_id
ORDER BY m.query_id
