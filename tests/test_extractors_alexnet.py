"""alexnet_conv3 with a randomly initialised network: shapes and determinism (real results need real weights)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import VPRBENCH, require_shared
from vpr_analytics.errors import VprError
from vpr_analytics.extractors import create
from vpr_analytics.extractors.alexnet import gaussian_projection


def test_needs_weights():
    with pytest.raises(VprError, match="needs AlexNet weights"):
        create("alexnet_conv3")
    with pytest.raises(VprError, match="not found"):
        create("alexnet_conv3", weights="/no/such/alexnet.pth")


def test_gaussian_projection_is_seeded_and_sliced():
    x = np.random.default_rng(0).random((3, 5000), dtype=np.float32)
    a = gaussian_projection(x, 16, seed=1)
    assert a.shape == (3, 16)
    assert np.array_equal(a, gaussian_projection(x, 16, seed=1))
    assert not np.allclose(a, gaussian_projection(x, 16, seed=2))
    # linear: projecting a sum is the sum of the projections
    assert np.allclose(gaussian_projection(x[:1] + x[1:2], 16, 1), a[0] + a[1], atol=1e-3)


def test_random_network_shapes_and_determinism():
    pytest.importorskip("torch", reason="PyTorch is an optional extra (pip install 'vpr-analytics[torch]')")
    require_shared(VPRBENCH)
    files = [VPRBENCH / "datasets" / "corridor" / side / "0000000.jpg" for side in ("query", "ref")]
    ext = create("alexnet_conv3", weights="random", dim=64, seed=3)
    first = np.stack([ext.describe_file(f) for f in files])
    again = np.stack([create("alexnet_conv3", weights="random", dim=64, seed=3).describe_file(f) for f in files])
    assert first.shape == (2, 64) and first.dtype == np.float32
    assert np.array_equal(first, again)
    sim = ext.similarity(first, first)
    assert np.allclose(np.diag(sim), 1.0, atol=1e-5)
