"""Extractors on real Corridor images (shape, determinism, self-match) and against loop oracles."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.conftest import VPRBENCH, require_shared
from tests.reference.cohog import cohog_hog_loops, cohog_match_loops
from vpr_analytics.errors import VprError
from vpr_analytics.extractors import BUILTIN, available, create, extractor_class
from vpr_analytics.extractors.base import cosine_similarity, read_image
from vpr_analytics.extractors.cohog import CohogExtractor, cohog_regions, convolutional_match, region_goodness
from vpr_analytics.extractors.parallel import describe_files
from vpr_analytics.extractors.sad import negative_mean_abs_difference, patch_normalise

CORRIDOR = VPRBENCH / "datasets" / "corridor"
# descriptor lengths: skimage HOG 31 x 31 blocks x 2 x 2 cells x 9 bins; OpenCV 63 x 63 one-cell
# blocks x 9; CoHOG 961 regions x 32 + 961 weights; SAD 64 x 32 pixels
DIMS = {"hog": 31 * 31 * 4 * 9, "hog_vprbench": 63 * 63 * 9, "cohog": 961 * 33, "sad": 64 * 32}


@pytest.fixture(scope="module")
def corridor_files():
    require_shared(CORRIDOR)
    return [CORRIDOR / "query" / f"{i:07d}.jpg" for i in range(4)] + [CORRIDOR / "ref" / f"{i:07d}.jpg" for i in range(4)]


@pytest.mark.parametrize("name", sorted(DIMS))
def test_real_images_shape_determinism_and_self_match(name, corridor_files):
    ext = create(name)
    first = describe_files(ext, corridor_files, workers=1, progress=False)
    again = describe_files(ext, corridor_files, workers=2, progress=False)
    assert first.shape == (8, DIMS[name]) and first.dtype == np.float32
    assert np.array_equal(first, again)  # same bytes whether one or two workers describe them
    sim = ext.similarity(first, first)
    assert sim.shape == (8, 8) and sim.dtype == np.float32
    # every image is its own best match (ties with another image allowed, never beaten)
    assert np.all(np.diag(sim) >= sim.max(axis=1) - 1e-5)


def test_registry_of_extractors_has_builtins():
    assert set(BUILTIN) <= set(available())
    assert extractor_class("cohog") is CohogExtractor
    with pytest.raises(VprError, match="unknown technique 'nope'"):
        create("nope")
    with pytest.raises(VprError, match=r"unknown parameter\(s\) \['colour'\]"):
        create("sad", colour=1)
    with pytest.raises(VprError, match="multiples of patch"):
        create("sad", width=30)
    with pytest.raises(VprError, match="preset must be one of"):
        create("hog", preset="fast")
    assert create("sad", width="32").params["width"] == 32  # CLI text converted to the default's type


def test_params_hash_changes_with_params():
    assert create("sad").params_hash == create("sad").params_hash
    assert create("sad").params_hash != create("sad", width=32).params_hash
    assert create("hog").params_hash != create("hog_vprbench").params_hash
    assert create("hog", preset="vprbench").params == create("hog_vprbench").params


def test_patch_normalise_hand_worked():
    # one 2 x 2 patch [[0, 2], [2, 4]]: mean 2, population std sqrt((4+0+0+4)/4) = sqrt(2)
    # -> [[-2, 0], [0, 2]] / sqrt(2); the second patch is constant -> 0
    image = np.array([[0, 2, 5, 5], [2, 4, 5, 5]], dtype=float)
    out = patch_normalise(image, 2)
    r = 1 / np.sqrt(2)
    assert np.allclose(out, [[-2 * r, 0, 0, 0], [0, 2 * r, 0, 0]])


def test_sad_similarity_hand_worked():
    # |[1, 2] - [0, 0]| mean = 1.5 ; |[1, 2] - [1, 4]| mean = 1 ; itself 0
    q = np.array([[1, 2]], np.float32)
    r = np.array([[0, 0], [1, 4], [1, 2]], np.float32)
    assert np.allclose(negative_mean_abs_difference(q, r), [[-1.5, -1.0, 0.0]])


def test_cosine_hand_worked():
    # [3, 4] . [4, 3] / 25 = 24 / 25; a zero vector has similarity 0 with everything
    sim = cosine_similarity(np.array([[3, 4], [0, 0]], np.float32), np.array([[4, 3], [3, 4]], np.float32))
    assert np.allclose(sim, [[0.96, 1.0], [0.0, 0.0]])


def test_cohog_hog_equals_the_loop_transcription():
    rng = np.random.default_rng(7)
    grey = rng.integers(0, 256, (64, 64), dtype=np.uint8)
    grey[:16, :32] = 40  # a flat area: zero gradients, an all-zero block stays zero
    ours = cohog_regions(grey, 16, 8)
    oracle = cohog_hog_loops(grey, 16, 8)
    assert ours.shape == (9, 32)
    assert np.allclose(ours, oracle, atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 4), st.integers(1, 5), st.integers(1, 6), st.integers(0, 10_000))
def test_convolutional_match_equals_loops(n_q, n_r, n_regions, seed):
    rng = np.random.default_rng(seed)
    q = rng.random((n_q, n_regions, 4), dtype=np.float32).round(1)  # rounding makes ties between regions
    r = rng.random((n_r, n_regions, 4), dtype=np.float32).round(1)
    good = (rng.random((n_q, n_regions)) < 0.6).astype(np.float32)
    good[0] = 0  # a query without good regions scores 0 everywhere
    ours = convolutional_match(q, good, r, workers=2)
    assert np.allclose(ours, cohog_match_loops(q, good, r), atol=1e-5)


def test_region_goodness_flat_image_has_no_good_region():
    # a constant image has local entropy 0 everywhere, below the 0.4 threshold
    good = region_goodness(np.full((512, 512), 90, np.uint8), CohogExtractor().params)
    assert good.shape == (961,) and good.sum() == 0


def test_unreadable_image_names_the_file(tmp_path):
    bad = tmp_path / "broken.jpg"
    bad.write_bytes(b"not a jpeg at all")
    with pytest.raises(VprError, match="broken.jpg: not a readable image"):
        read_image(bad, colour=False)
    with pytest.raises(VprError, match="missing.png: cannot read"):
        describe_files(create("sad"), [tmp_path / "missing.png"], workers=1, progress=False)


@pytest.mark.parametrize("ext", [".png", ".jpg", ".bmp", ".tiff", ".webp"])
def test_image_size_from_the_header_matches_the_decoder(tmp_path, ext):
    import cv2

    from vpr_analytics.extractors.image_files import image_size

    image = np.random.default_rng(3).integers(0, 256, (37, 53, 3), dtype=np.uint8)
    path = tmp_path / f"i{ext}"
    assert cv2.imwrite(str(path), image)
    assert image_size(path) == (53, 37)
    assert read_image(path, colour=True).shape == (37, 53, 3)
    with pytest.raises(VprError, match=r"53 x 37 = 1961 pixels exceeds --max-pixels \(1960\)"):
        read_image(path, colour=False, max_pixels=1960)
