"""Similarity from descriptors: cosine and -L2, blockwise, against direct numpy/scipy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.distance import cdist

from vpr_analytics.errors import VprError
from vpr_analytics.ingest.descriptors import similarity_matrix


def test_hand_worked_cosine_and_l2():
    # q0 = (3, 4), r0 = (1, 0), r1 = (0, 2): cosine 3/5 = 0.6 and 4/5 = 0.8;
    # L2: |(2, 4)| = sqrt(20), |(3, 2)| = sqrt(13), negated
    q = np.array([[3.0, 4.0]])
    r = np.array([[1.0, 0.0], [0.0, 2.0]])
    np.testing.assert_allclose(similarity_matrix(q, r, metric="cosine"), [[0.6, 0.8]], rtol=1e-6)
    np.testing.assert_allclose(similarity_matrix(q, r, metric="l2"), [[-np.sqrt(20), -np.sqrt(13)]], rtol=1e-6)


def test_zero_descriptor_has_cosine_zero():
    got = similarity_matrix(np.zeros((1, 3)), np.eye(3), metric="cosine")
    np.testing.assert_array_equal(got, np.zeros((1, 3), np.float32))


descs = st.integers(1, 4).flatmap(lambda d: st.tuples(
    arrays(np.float64, st.tuples(st.integers(1, 9), st.just(d)), elements=st.integers(-5, 5).map(float)),
    arrays(np.float64, st.tuples(st.integers(1, 9), st.just(d)), elements=st.integers(-5, 5).map(float)),
))


@settings(max_examples=40, deadline=None)
@given(descs, st.sampled_from(["cosine", "l2"]), st.integers(1, 4))
def test_blockwise_matches_direct(pair, metric, block_rows):
    q, r = pair
    # a tiny block budget forces several blocks of queries; the result must not depend on it
    got = similarity_matrix(q, r, metric=metric, block_bytes=block_rows * 8 * r.shape[0] * 3)
    assert got.dtype == np.float32 and got.shape == (q.shape[0], r.shape[0])
    if metric == "l2":
        want = -cdist(q, r)
    else:
        qn = np.linalg.norm(q, axis=1)[:, None]
        rn = np.linalg.norm(r, axis=1)[None, :]
        with np.errstate(invalid="ignore", divide="ignore"):
            want = np.where((qn > 0) & (rn > 0), (q @ r.T) / (qn * rn), 0.0)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


def test_errors():
    with pytest.raises(VprError, match="descriptor dimensions differ: q.npy has 3 per query, r.npy has 2"):
        similarity_matrix(np.ones((2, 3)), np.ones((2, 2)), query_source="q.npy", ref_source="r.npy")
    with pytest.raises(VprError, match=r"r.npy: 1 NaN or infinite value\(s\)"):
        similarity_matrix(np.ones((2, 2)), np.array([[1.0, np.inf]]), ref_source="r.npy")
    with pytest.raises(VprError, match="--metric must be one of cosine, l2"):
        similarity_matrix(np.ones((1, 1)), np.ones((1, 1)), metric="dot")
