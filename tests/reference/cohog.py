"""A literal, loop-by-loop transcription of CoHOG's HOG and matching (SPEC 9), as the oracle."""

from __future__ import annotations

import math

import cv2
import numpy as np


def cohog_hog_loops(grey: np.ndarray, cell: int = 16, bins: int = 8) -> np.ndarray:
    img = np.sqrt(grey / float(np.max(grey))) * 255
    gx = cv2.Sobel(img, cv2.CV_64F, 1, 0, ksize=5)
    gy = cv2.Sobel(img, cv2.CV_64F, 0, 1, ksize=5)
    mag = np.abs(0.5 * gx + 0.5 * gy)
    ang = cv2.phase(gx, gy, angleInDegrees=True)
    unit = 360 // bins
    n_rows, n_cols = grey.shape[0] // cell, grey.shape[1] // cell
    hist = np.zeros((n_rows, n_cols, bins))
    for i in range(n_rows):
        for j in range(n_cols):
            for y in range(i * cell, (i + 1) * cell):
                for x in range(j * cell, (j + 1) * cell):
                    strength = np.float32(mag[y, x])
                    angle = np.float32(ang[y, x])
                    idx = int(angle / np.float32(unit))
                    mod = np.float32(math.fmod(angle, unit))
                    lo, hi = (idx - 1, idx % bins) if idx == bins else (idx, (idx + 1) % bins)
                    hist[i, j, lo] += strength * (np.float32(1) - mod / np.float32(unit))
                    hist[i, j, hi] += strength * (mod / np.float32(unit))
    out = []
    for i in range(n_rows - 1):
        for j in range(n_cols - 1):
            v = list(hist[i, j]) + list(hist[i, j + 1]) + list(hist[i + 1, j]) + list(hist[i + 1, j + 1])
            norm = math.sqrt(sum(e * e for e in v))
            out.append([e / norm for e in v] if norm else v)
    return np.asarray(out)


def cohog_match_loops(q_regions: np.ndarray, q_good: np.ndarray, r_regions: np.ndarray) -> np.ndarray:
    """S[q, r] = sum_i max_j <q_i, r_j> * good_i / sum_i good_i (0 without good regions)."""
    out = np.zeros((len(q_regions), len(r_regions)))
    for a, (q, g) in enumerate(zip(q_regions, q_good, strict=True)):
        for b, r in enumerate(r_regions):
            best = (q.astype(np.float64) @ r.astype(np.float64).T).max(axis=1)
            out[a, b] = (best * g).sum() / g.sum() if g.sum() else 0.0
    return out
