-- name: evidence/query_evidence
-- description: Per technique and test query: the model that decides it (evidence_test), its
-- description: calibrated evidence, bin, the bin's likelihoods and the posterior P(M | z)
-- description: (docs/methods.md §3), with the top-1 match and whether it is correct.
-- input: evidence_test (model, query_id)  the queries each model decides
-- input: evidence_calibrated (technique, model, query_id, top1_ref_id, correct, value, z, bin)  evidence/calibrated
-- input: evidence_likelihoods (technique, model, bin, likelihood_match, likelihood_mismatch, posterior_match)
SELECT z.technique, z.query_id, z.model, z.top1_ref_id, z.correct, z.value, z.z, z.bin,
       l.likelihood_match, l.likelihood_mismatch, l.posterior_match AS posterior
FROM evidence_test AS t
JOIN evidence_calibrated AS z ON z.model = t.model AND z.query_id = t.query_id
JOIN evidence_likelihoods AS l ON l.technique = z.technique AND l.model = z.model AND l.bin = z.bin
ORDER BY z.technique, z.query_id
