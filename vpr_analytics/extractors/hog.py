"""HOG: one histogram-of-oriented-gradients descriptor per image, cosine similarity (docs/methods.md §9).

Preset `thesis` (default): the thesis text, on scikit-image's HOG: grey image resized to
512 x 512, cells 16 x 16, blocks of 2 x 2 cells (32 x 32 pixels), 9 orientation bins,
L2-Hys block normalisation. Preset `vprbench`: the settings behind VPR-Bench's
precomputed HOG matrices: OpenCV `HOGDescriptor(winSize 512x512, blockSize 16x16,
blockStride 8x8, cellSize 16x16, 9 bins)` on the colour image resized to 512 x 512 (as
VPR-Bench's HOG_VPR.py does with the BGR image from `cv2.imread`; OpenCV takes, per pixel,
the channel with the strongest gradient).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from ..errors import VprError
from .base import Extractor

PRESETS = ("thesis", "vprbench")
# cells per block and block stride (pixels) of each preset, used where the parameter is 0
PRESET_BLOCKS = {"thesis": (2, 16), "vprbench": (1, 8)}


class HogExtractor(Extractor):
    name = "hog"
    colour = True  # the vprbench preset needs colour; the thesis preset converts to grey itself
    defaults: ClassVar[dict[str, Any]] = {
        "preset": "thesis", "size": 512, "cell": 16, "block": 0, "block_stride": 0, "bins": 9,
    }

    def check_params(self) -> None:
        p = self.params
        if p["preset"] not in PRESETS:
            raise VprError(f"technique {self.name}: preset must be one of {', '.join(PRESETS)}, got {p['preset']!r}")
        block, stride = PRESET_BLOCKS[p["preset"]]
        p["block"] = p["block"] or block
        p["block_stride"] = p["block_stride"] or stride
        if min(p["size"], p["cell"], p["block"], p["bins"], p["block_stride"]) < 1 or p["size"] < p["cell"] * p["block"]:
            raise VprError(f"technique {self.name}: size, cell, block, block_stride, bins must be positive "
                           "and size >= cell x block")
        if p["preset"] == "thesis" and p["block_stride"] != p["cell"]:
            raise VprError(f"technique {self.name}: preset thesis (scikit-image) strides blocks by one cell; "
                           f"block_stride must be {p['cell']}")

    def describe_image(self, image: np.ndarray) -> np.ndarray:
        import cv2

        p = self.params
        size = (p["size"], p["size"])
        if p["preset"] == "vprbench":
            block_px = p["cell"] * p["block"]
            hog = cv2.HOGDescriptor(size, (block_px, block_px), (p["block_stride"], p["block_stride"]),
                                    (p["cell"], p["cell"]), p["bins"])
            return np.asarray(hog.compute(cv2.resize(image, size)), dtype=np.float32).reshape(-1)
        from skimage.feature import hog as sk_hog

        grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        return sk_hog(cv2.resize(grey, size), orientations=p["bins"], pixels_per_cell=(p["cell"], p["cell"]),
                      cells_per_block=(p["block"], p["block"]), block_norm="L2-Hys",
                      feature_vector=True).astype(np.float32)


class HogVprbenchExtractor(HogExtractor):
    """`hog` with preset `vprbench` (a separate id, so both presets can sit in one dataset)."""

    name = "hog_vprbench"
    defaults: ClassVar[dict[str, Any]] = {**HogExtractor.defaults, "preset": "vprbench"}
