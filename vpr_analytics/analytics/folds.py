"""k-fold assignment of queries (docs/methods.md §4): contiguous by default, interleaved or seeded random."""

from __future__ import annotations

import numpy as np
import polars as pl

from ..errors import VprError
from ..settings.analyses import FOLD_ORDERS as FOLD_ORDERS
from ..settings.analyses import FoldSettings


def assign_folds(query_ids: np.ndarray | list[int], k: int, order: str = FoldSettings.fold_order,
                 seed: int = FoldSettings.seed) -> np.ndarray:
    """The fold (0..k-1) of each query id, aligned with `query_ids`.

    contiguous: `numpy.array_split` of the ids in ascending order; interleaved: position in
    ascending order mod k; random: contiguous split of a permutation drawn with `seed`.
    """
    ids = np.asarray(query_ids)
    if order not in FOLD_ORDERS:
        raise VprError(f"unknown fold order {order!r}; choose one of {', '.join(FOLD_ORDERS)}")
    if k < 2:
        raise VprError(f"--folds must be at least 2, got {k}")
    if k > ids.size:
        raise VprError(f"--folds {k} is more than the {ids.size} queries")
    position = np.empty(ids.size, dtype=np.int64)
    position[np.argsort(ids, kind="stable")] = np.arange(ids.size)
    if order == "interleaved":
        return (position % k).astype(np.int32)
    if order == "random":
        perm = np.random.default_rng(seed).permutation(ids.size)
        position = perm[position]
    folds = np.empty(ids.size, dtype=np.int32)
    for f, block in enumerate(np.array_split(np.arange(ids.size), k)):
        folds[block] = f
    return folds[position]


def fold_frame(query_ids: np.ndarray | list[int], k: int, order: str = FoldSettings.fold_order,
               seed: int = FoldSettings.seed) -> pl.DataFrame:
    """A (query_id, fold) frame, ready to join or register with the engine."""
    ids = np.asarray(query_ids)
    return pl.DataFrame({"query_id": ids.astype(np.int32), "fold": assign_folds(ids, k, order, seed)})
