-- name: evidence/likelihoods
-- description: Per technique, model and bin: likelihoods and posterior (docs/methods.md §3).
-- description: `bayes`: P(b|M) = (W_b + alpha) / (W + alpha B), P(b|~M) = (Y_b + alpha) / (Y + alpha B);
-- description: `thesis`: P(b|M) = W_b / X_b, P(b|~M) = Y_b / X_b. Edge rule (here only): a likelihood
-- description: with a zero denominator (an empty bin under `thesis`; W = 0 or Y = 0 with alpha = 0)
-- description: is undefined, and then both likelihoods are NULL = no evidence. Posterior
-- description: P(M|b) = P(M) P(b|M) / (P(M) P(b|M) + P(~M) P(b|~M)); no evidence or a zero
-- description: denominator gives the prior.
-- param: likelihood  'bayes' or 'thesis'
-- param: alpha       the smoothing of `bayes` (>= 0)
-- param: bins        the number of bins B
-- input: evidence_bin_counts (technique, model, bin, n_bin, n_match_bin, n_mismatch_bin)  evidence/bin_counts
-- input: evidence_calibration (technique, model, n_train, n_match, n_mismatch, prior_match, value_min, value_max)
WITH raw AS (
    SELECT b.technique, b.model, b.bin, b.n_bin, b.n_match_bin, b.n_mismatch_bin,
           c.n_train, c.n_match, c.n_mismatch, c.prior_match, c.value_min, c.value_max,
           CASE WHEN $likelihood = 'thesis'
                THEN CASE WHEN b.n_bin > 0 THEN CAST(b.n_match_bin AS DOUBLE) / b.n_bin END
                ELSE CASE WHEN c.n_match + $alpha * $bins > 0
                          THEN (b.n_match_bin + $alpha) / (c.n_match + $alpha * $bins) END
           END AS lm,
           CASE WHEN $likelihood = 'thesis'
                THEN CASE WHEN b.n_bin > 0 THEN CAST(b.n_mismatch_bin AS DOUBLE) / b.n_bin END
                ELSE CASE WHEN c.n_mismatch + $alpha * $bins > 0
                          THEN (b.n_mismatch_bin + $alpha) / (c.n_mismatch + $alpha * $bins) END
           END AS lmm
    FROM evidence_bin_counts AS b
    JOIN evidence_calibration AS c ON b.technique = c.technique AND b.model = c.model
),
lik AS (
    SELECT *,
           CASE WHEN lm IS NULL OR lmm IS NULL THEN NULL ELSE lm END AS likelihood_match,
           CASE WHEN lm IS NULL OR lmm IS NULL THEN NULL ELSE lmm END AS likelihood_mismatch
    FROM raw
)
SELECT technique, model, bin, n_bin, n_match_bin, n_mismatch_bin,
       n_train, n_match, n_mismatch, prior_match, value_min, value_max,
       likelihood_match, likelihood_mismatch,
       CASE WHEN likelihood_match IS NULL THEN prior_match
            WHEN prior_match * likelihood_match + (1.0 - prior_match) * likelihood_mismatch = 0.0 THEN prior_match
            ELSE prior_match * likelihood_match
                 / (prior_match * likelihood_match + (1.0 - prior_match) * likelihood_mismatch)
       END AS posterior_match
FROM lik
ORDER BY technique, model, bin
