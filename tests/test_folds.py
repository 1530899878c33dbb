"""Fold assignment (SPEC 4)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vpr_analytics.analytics.folds import assign_folds
from vpr_analytics.errors import VprError


def test_contiguous_is_array_split_of_sorted_ids():
    ids = np.array([5, 1, 3, 0, 2, 4, 6])
    folds = assign_folds(ids, 3)
    # sorted ids 0..6 split [0,1,2] [3,4] [5,6]
    assert dict(zip(ids.tolist(), folds.tolist(), strict=True)) == {0: 0, 1: 0, 2: 0, 3: 1, 4: 1, 5: 2, 6: 2}
    assert assign_folds(np.arange(7), 3, "interleaved").tolist() == [0, 1, 2, 0, 1, 2, 0]


@given(st.integers(2, 40), st.integers(2, 6), st.sampled_from(["contiguous", "interleaved", "random"]), st.integers(0, 5))
def test_folds_partition_queries(n, k, order, seed):
    if k > n:
        with pytest.raises(VprError):
            assign_folds(np.arange(n), k, order, seed)
        return
    folds = assign_folds(np.arange(n), k, order, seed)
    sizes = np.bincount(folds, minlength=k)
    assert sizes.sum() == n and sizes.min() >= n // k and sizes.max() <= -(-n // k)
    assert np.array_equal(folds, assign_folds(np.arange(n), k, order, seed))


def test_bad_folds():
    with pytest.raises(VprError, match="at least 2"):
        assign_folds(np.arange(5), 1)
    with pytest.raises(VprError, match="unknown fold order"):
        assign_folds(np.arange(5), 2, "zigzag")
