"""Plain numpy oracle for the protocol sweep (docs/methods.md §11): R@1 and R@5 from the top-5 lists."""

from __future__ import annotations

import numpy as np

from .metrics import ranked_refs


def sweep(sim: np.ndarray, gap: np.ndarray, limits: list[float]) -> list[tuple[float, float]]:
    """(R@1, R@5) per limit; `gap[q, r]` is the protocol's distance of ref r from query q (frames, or
    squared metres with limits squared by the caller); a listed ref is a hit when gap <= limit."""
    order = ranked_refs(sim)[:, :5]
    rows = np.arange(sim.shape[0])[:, None]
    listed = gap[rows, order]  # Q x min(5, R)
    out = []
    for limit in limits:
        hit = listed <= limit
        out.append((float(hit[:, 0].mean()), float(hit.any(axis=1).mean())))
    return out


def frame_gap(n_queries: int, n_refs: int) -> np.ndarray:
    """|ref id - query id| for frame-aligned ids."""
    return np.abs(np.arange(n_refs)[None, :] - np.arange(n_queries)[:, None]).astype(np.float64)


def squared_distance(qxy: np.ndarray, rxy: np.ndarray) -> np.ndarray:
    dx = qxy[:, 0][:, None] - rxy[:, 0][None, :]
    dy = qxy[:, 1][:, None] - rxy[:, 1][None, :]
    return dx * dx + dy * dy
