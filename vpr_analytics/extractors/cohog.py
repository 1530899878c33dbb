"""CoHOG (Zaffar et al., RA-L 2020) as VPR-Bench runs it, exactly per docs/methods.md §9.

Descriptor of an image (flat float32): its 961 region descriptors (31 x 31 blocks of
2 x 2 cells, 32 values each, row-major) followed by the 961 region goodness weights.
Similarity of a query with a reference: for every good query region the best dot product
with any reference region, averaged over the query's good regions (0 if it has none).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from ..errors import VprError
from .base import Extractor
from .parallel import default_workers

MATCH_BLOCK = 1 << 21  # dot products per matmul of the region matching


class CohogExtractor(Extractor):
    name = "cohog"
    defaults: ClassVar[dict[str, Any]] = {
        "size": 512, "cell": 16, "bins": 8, "entropy_size": 100, "entropy_radius": 5, "entropy_threshold": 0.4,
    }

    def check_params(self) -> None:
        p = self.params
        if p["size"] % p["cell"] or p["size"] // p["cell"] < 2 or 360 % p["bins"]:
            raise VprError(f"technique {self.name}: size must be a multiple of cell (>= 2 cells) and bins divide 360")

    @property
    def n_side(self) -> int:
        return self.params["size"] // self.params["cell"] - 1

    @property
    def depth(self) -> int:
        return 4 * self.params["bins"]

    def describe_image(self, image: np.ndarray) -> np.ndarray:
        import cv2

        size = self.params["size"]
        grey = cv2.resize(image, (size, size))  # `image` is grey uint8 (colour = False)
        regions = cohog_regions(grey, self.params["cell"], self.params["bins"])
        goodness = region_goodness(grey, self.params)
        return np.concatenate([regions.reshape(-1), goodness]).astype(np.float32)

    def split(self, desc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N x 961 x 32 regions, N x 961 goodness) from N stacked descriptors."""
        n_regions = self.n_side ** 2
        desc = np.asarray(desc, dtype=np.float32)
        if desc.ndim != 2 or desc.shape[1] != n_regions * (self.depth + 1):
            raise VprError(f"technique {self.name}: descriptors of shape {desc.shape} do not match its parameters")
        regions = desc[:, : n_regions * self.depth].reshape(-1, n_regions, self.depth)
        return regions, desc[:, n_regions * self.depth:]

    def similarity(self, q_desc: np.ndarray, r_desc: np.ndarray) -> np.ndarray:
        q_regions, q_good = self.split(q_desc)
        r_regions, _ = self.split(r_desc)
        return convolutional_match(q_regions, q_good, r_regions)


def cohog_regions(grey: np.ndarray, cell: int, bins: int) -> np.ndarray:
    """CoHOG's own HOG of a grey uint8 image: (n_side^2, 4 bins) L2-normalised 2 x 2-cell blocks.

    Mirrors VPR-Bench's hog.pyx: sqrt-normalised intensities x 255, 5 x 5 Sobel gradients,
    "magnitude" |0.5 gx + 0.5 gy|, signed angle in [0, 360) degrees, each pixel's magnitude
    split linearly between its bin and the next (wrapping); the per-pixel arithmetic is in
    float32 as the Cython original's `cdef float` variables are.
    """
    import cv2

    img = np.sqrt(grey / float(grey.max() or 1)) * 255  # a black image stays black (the original divides by 0)
    gx = cv2.Sobel(img, cv2.CV_64F, 1, 0, ksize=5)
    gy = cv2.Sobel(img, cv2.CV_64F, 0, 1, ksize=5)
    magnitude = np.abs(cv2.addWeighted(gx, 0.5, gy, 0.5, 0)).astype(np.float32)
    angle = cv2.phase(gx, gy, angleInDegrees=True).astype(np.float32)
    unit = np.float32(360 // bins)
    low = (angle / unit).astype(np.int64)
    mod = np.fmod(angle, unit)
    full = low == bins  # an angle rounded up to 360: all of it to the last bin (mod is 0)
    high = np.where(full, 0, (low + 1) % bins)
    low = np.where(full, bins - 1, low)
    w_high = magnitude * (mod / unit)
    w_low = magnitude * (np.float32(1) - mod / unit)

    h, w = grey.shape
    n_rows, n_cols = h // cell, w // cell
    rows = np.arange(h)[:, None] // cell
    cols = np.arange(w)[None, :] // cell
    cell_id = (rows * n_cols + cols)[: n_rows * cell, : n_cols * cell]
    crop = (slice(0, n_rows * cell), slice(0, n_cols * cell))
    n_bins = n_rows * n_cols * bins
    hist = (np.bincount((cell_id * bins + low[crop]).ravel(), w_low[crop].ravel().astype(np.float64), n_bins)
            + np.bincount((cell_id * bins + high[crop]).ravel(), w_high[crop].ravel().astype(np.float64), n_bins))
    hist = hist.reshape(n_rows, n_cols, bins)
    blocks = np.concatenate([hist[:-1, :-1], hist[:-1, 1:], hist[1:, :-1], hist[1:, 1:]], axis=2)
    blocks = blocks.reshape(-1, 4 * bins)
    norms = np.sqrt((blocks ** 2).sum(axis=1))
    blocks[norms > 0] /= norms[norms > 0, None]  # an all-zero block stays zero
    return blocks.astype(np.float32)


def region_goodness(grey: np.ndarray, params: dict[str, Any]) -> np.ndarray:
    """1 for regions whose mean local entropy (bits, as a share of 8) is >= the threshold, else 0."""
    import cv2
    from skimage.filters.rank import entropy
    from skimage.morphology import disk

    size, cell = params["size"], params["cell"]
    small = cv2.resize(grey, (params["entropy_size"], params["entropy_size"]))
    ent = cv2.resize(entropy(small, disk(params["entropy_radius"])), (size, size))
    n_cells = size // cell
    per_cell = ent[: n_cells * cell, : n_cells * cell].reshape(n_cells, cell, n_cells, cell).sum(axis=(1, 3))
    per_region = per_cell[:-1, :-1] + per_cell[:-1, 1:] + per_cell[1:, :-1] + per_cell[1:, 1:]
    share = per_region / (8 * (2 * cell) * (2 * cell))
    return (share >= params["entropy_threshold"]).astype(np.float32).reshape(-1)


def convolutional_match(q_regions: np.ndarray, q_good: np.ndarray, r_regions: np.ndarray,
                        *, workers: int | None = None) -> np.ndarray:
    """Q x R CoHOG similarities: mean over good query regions of the best dot product with any ref region.

    Blocks of queries and references: the good regions of a query block are stacked,
    multiplied with the regions of a reference block in one matmul small enough to stay
    in cache, max-pooled over the reference regions, and summed per query (a segment
    sum). Query blocks run on `workers` threads, each with a single-threaded BLAS (with
    threadpoolctl installed; many tiny multi-threaded matmuls are far slower).
    """
    n_q, n_regions, depth = q_regions.shape
    n_r = r_regions.shape[0]
    out = np.zeros((n_q, n_r), dtype=np.float32)
    refs = np.ascontiguousarray(r_regions.reshape(n_r * n_regions, depth).T)  # depth x (R * regions)
    q_step = max(1, MATCH_BLOCK // (n_regions * n_regions))
    blocks = [(q0, min(n_q, q0 + q_step)) for q0 in range(0, n_q, q_step)]

    def run(block: tuple[int, int]) -> None:
        q0, q1 = block
        out[q0:q1] = _match_block(q_regions[q0:q1], q_good[q0:q1] > 0, refs, n_r, n_regions)

    with _single_threaded_blas():
        if (workers or default_workers()) > 1 and len(blocks) > 1:
            from concurrent.futures import ThreadPoolExecutor

            with ThreadPoolExecutor(workers or default_workers()) as pool:
                list(pool.map(run, blocks))
        else:
            for block in blocks:
                run(block)
    return out


def _match_block(q_regions: np.ndarray, good: np.ndarray, refs: np.ndarray, n_r: int, n_regions: int) -> np.ndarray:
    n_good = good.sum(axis=1)
    block = np.zeros((q_regions.shape[0], n_r), dtype=np.float32)
    rows = q_regions[good]  # (good regions of the block) x depth
    has = n_good > 0
    if not rows.shape[0]:
        return block
    owner = np.repeat(np.arange(q_regions.shape[0]), n_good)
    starts = np.searchsorted(owner, np.arange(q_regions.shape[0]))[has]
    r_step = max(1, MATCH_BLOCK // (rows.shape[0] * n_regions))
    for r0 in range(0, n_r, r_step):
        r1 = min(n_r, r0 + r_step)
        dots = rows @ refs[:, r0 * n_regions: r1 * n_regions]
        best = dots.reshape(rows.shape[0], r1 - r0, n_regions).max(axis=2)
        block[has, r0:r1] = np.add.reduceat(best, starts, axis=0)
    block[has] /= n_good[has, None]
    return block


def _single_threaded_blas():  # noqa: ANN202 - a context manager
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # optional: without it BLAS keeps its own threads
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")
