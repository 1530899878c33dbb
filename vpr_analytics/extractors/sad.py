"""SAD: patch-normalised sum of absolute differences of downsampled grey images (docs/methods.md §9).

The low-resolution baseline of the Corridor and SeqSLAM papers: grey, resized to
`width` x `height` (64 x 32 by default; a per-dataset setting in the registry), each
non-overlapping `patch` x `patch` patch shifted to zero mean and scaled to unit standard
deviation (a constant patch becomes 0); similarity = minus the mean absolute difference.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from ..errors import VprError
from .base import BLOCK_ELEMENTS, Extractor


class SadExtractor(Extractor):
    name = "sad"
    defaults: ClassVar[dict[str, Any]] = {"width": 64, "height": 32, "patch": 8}

    def check_params(self) -> None:
        p = self.params
        if min(p.values()) < 1 or p["width"] % p["patch"] or p["height"] % p["patch"]:
            raise VprError(f"technique {self.name}: width ({p['width']}) and height ({p['height']}) must be "
                           f"positive multiples of patch ({p['patch']})")

    def describe_image(self, image: np.ndarray) -> np.ndarray:
        import cv2

        p = self.params
        small = cv2.resize(image, (p["width"], p["height"]), interpolation=cv2.INTER_AREA).astype(np.float64)
        return patch_normalise(small, p["patch"]).astype(np.float32).reshape(-1)

    def similarity(self, q_desc: np.ndarray, r_desc: np.ndarray) -> np.ndarray:
        return negative_mean_abs_difference(q_desc, r_desc)


def patch_normalise(image: np.ndarray, patch: int) -> np.ndarray:
    """Each patch x patch tile to zero mean and unit (population) standard deviation; constant tiles to 0."""
    h, w = image.shape
    tiles = image.reshape(h // patch, patch, w // patch, patch)
    mean = tiles.mean(axis=(1, 3), keepdims=True)
    std = tiles.std(axis=(1, 3), keepdims=True)
    out = np.where(std > 0, (tiles - mean) / np.where(std > 0, std, 1), 0.0)
    return out.reshape(h, w)


def negative_mean_abs_difference(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """-mean |q_i - r_j| for every pair of rows, in blocks of query rows (SciPy's cityblock distance)."""
    from scipy.spatial.distance import cdist

    q = np.asarray(q, dtype=np.float32)
    r = np.asarray(r, dtype=np.float32)
    out = np.empty((q.shape[0], r.shape[0]), dtype=np.float32)
    step = max(1, BLOCK_ELEMENTS // 8 // max(1, r.shape[0]))
    for start in range(0, q.shape[0], step):
        block = cdist(q[start:start + step], r, metric="cityblock")
        out[start:start + step] = -block / q.shape[1]
    return out
