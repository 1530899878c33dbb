-- name: fusion/normalised
-- description: The normalised similarity of docs/methods.md §5, defined here only (fusion and voting's
-- description: confidence read it): for each row of normalise_values, a similarity D of the technique's
-- description: list for the query with lo = min D and hi = max D over the query's full similarity
-- description: vector (score_stats, so stored values are exact under top-K storage too),
-- description: D^ = max((D - lo) / (hi - lo) - eps, eps); a constant vector (hi = lo) gives eps
-- description: everywhere. Computed in double; `system` (the caller's grouping) is passed through.
-- param: eps  the floor of the normalised similarity (docs/methods.md §5: 0.001)
-- input: normalise_values (system, technique, query_id, ref_id, similarity, lo, hi)
SELECT system,
       technique,
       query_id,
       ref_id,
       CASE WHEN hi > lo THEN greatest((CAST(similarity AS DOUBLE) - lo) / (hi - lo) - $eps, $eps)
            ELSE $eps END AS normalised
FROM normalise_values
