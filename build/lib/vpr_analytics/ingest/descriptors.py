"""Similarity matrices from query and reference descriptors, computed in blocks of queries.

`cosine`: dot products of L2-normalised descriptors (an all-zero descriptor has
similarity 0 with everything). `l2`: minus the Euclidean distance. Each block of queries
is computed in float64 and stored as float32, so working memory stays near
`block_bytes` however many queries there are.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import VprError
from .readers import finite_or_error

METRICS = ("cosine", "l2")
BLOCK_BYTES = 64 << 20


def _normalised(d: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(d, axis=1, keepdims=True)
    return np.divide(d, norms, out=np.zeros_like(d), where=norms > 0)


def similarity_matrix(queries: np.ndarray, refs: np.ndarray, *, metric: str = "cosine",
                      query_source: Path | str = "queries", ref_source: Path | str = "refs",
                      block_bytes: int = BLOCK_BYTES) -> np.ndarray:
    """The Q x R float32 similarity of every query descriptor with every reference descriptor."""
    if metric not in METRICS:
        raise VprError(f"--metric must be one of {', '.join(METRICS)}, got {metric!r}")
    for d, src in ((queries, query_source), (refs, ref_source)):
        if d.ndim != 2 or d.size == 0:
            raise VprError(f"{src}: descriptors must be a non-empty N x D matrix, got shape {d.shape}")
        finite_or_error(d, src, "descriptors")
    if queries.shape[1] != refs.shape[1]:
        raise VprError(f"descriptor dimensions differ: {query_source} has {queries.shape[1]} per query, "
                       f"{ref_source} has {refs.shape[1]} per reference")
    q64, r64 = queries.astype(np.float64), refs.astype(np.float64)
    with np.errstate(over="ignore", invalid="ignore"):  # overflow gives inf scores, refused by the ingest
        return _blocks(q64, r64, metric, block_bytes)


def _blocks(q64: np.ndarray, r64: np.ndarray, metric: str, block_bytes: int) -> np.ndarray:
    if metric == "cosine":
        q64, r64 = _normalised(q64), _normalised(r64)
    r_sq = (r64 * r64).sum(axis=1)
    n_q, n_r = q64.shape[0], r64.shape[0]
    block = max(1, block_bytes // (8 * max(n_r, 1) * 3))
    out = np.empty((n_q, n_r), dtype=np.float32)
    for start in range(0, n_q, block):
        qb = q64[start:start + block]
        dots = qb @ r64.T
        if metric == "cosine":
            out[start:start + block] = dots
        else:
            sq = (qb * qb).sum(axis=1)[:, None] + r_sq[None, :] - 2.0 * dots
            out[start:start + block] = -np.sqrt(np.maximum(sq, 0.0))
    return out
