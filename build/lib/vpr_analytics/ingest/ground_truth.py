"""Ground truth as (query_id, ref_id) pairs, built from the formats users bring."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pyarrow as pa

from ..errors import VprError


@dataclass(frozen=True)
class GroundTruth:
    n_queries: int
    n_refs: int
    query_ids: np.ndarray  # int32, one entry per acceptable (query, ref) pair
    ref_ids: np.ndarray  # int32
    kind: str  # vprbench_npy | boolean_matrix | pairs_csv | tolerance
    source: str

    def __post_init__(self) -> None:
        where = f"ground truth {self.source}"
        if self.n_queries < 1 or self.n_refs < 1:
            raise VprError(f"{where}: needs at least one query and one reference, got {self.n_queries} x {self.n_refs}")
        q, r = np.asarray(self.query_ids), np.asarray(self.ref_ids)
        if q.shape != r.shape or q.ndim != 1:
            raise VprError(f"{where}: query and ref id lists differ in shape")
        if q.size:
            if q.min() < 0 or q.max() >= self.n_queries:
                bad = q[(q < 0) | (q >= self.n_queries)][0]
                raise VprError(f"{where}: query id {bad} is out of range 0..{self.n_queries - 1}")
            if r.min() < 0 or r.max() >= self.n_refs:
                bad = r[(r < 0) | (r >= self.n_refs)][0]
                raise VprError(f"{where}: ref id {bad} is out of range 0..{self.n_refs - 1}")

    @classmethod
    def from_lists(cls, lists: Sequence[Sequence[int]], n_refs: int, *, kind: str, source: str) -> GroundTruth:
        """GT from one list of acceptable ref ids per query (query i is the i-th list)."""
        qs = [np.full(len(refs), i, dtype=np.int64) for i, refs in enumerate(lists)]
        rs = [np.asarray(refs, dtype=np.int64).reshape(-1) for refs in lists]
        q = np.concatenate(qs) if qs else np.zeros(0, np.int64)
        r = np.concatenate(rs) if rs else np.zeros(0, np.int64)
        return cls.from_pairs(q, r, len(lists), n_refs, kind=kind, source=source)

    @classmethod
    def from_pairs(cls, q: np.ndarray, r: np.ndarray, n_queries: int, n_refs: int, *, kind: str, source: str) -> GroundTruth:
        q = np.asarray(q, dtype=np.int64)
        r = np.asarray(r, dtype=np.int64)
        gt = cls(n_queries, n_refs, q, r, kind, source)  # range checks before narrowing
        order = np.lexsort((r, q))
        pairs = np.unique(np.stack([q[order], r[order]], axis=1), axis=0) if q.size else np.zeros((0, 2), np.int64)
        return cls(gt.n_queries, gt.n_refs, pairs[:, 0].astype(np.int32), pairs[:, 1].astype(np.int32), kind, source)

    @classmethod
    def from_matrix(cls, matrix: np.ndarray, *, kind: str, source: str) -> GroundTruth:
        """GT from a boolean Q x R matrix (True = acceptable)."""
        m = np.asarray(matrix)
        if m.ndim != 2:
            raise VprError(f"ground truth {source}: expected a 2-D boolean matrix, got shape {m.shape}")
        q, r = np.nonzero(m)
        return cls.from_pairs(q, r, m.shape[0], m.shape[1], kind=kind, source=source)

    @classmethod
    def tolerance(cls, n_queries: int, n_refs: int, n: int, *, source: str = "") -> GroundTruth:
        """"Same index +- n" for frame-aligned sequences (query i matches refs i-n..i+n)."""
        if n < 0:
            raise VprError(f"GT tolerance must be >= 0, got {n}")
        q = np.repeat(np.arange(n_queries), 2 * n + 1)
        r = q + np.tile(np.arange(-n, n + 1), n_queries)
        keep = (r >= 0) & (r < n_refs)
        return cls.from_pairs(q[keep], r[keep], n_queries, n_refs, kind="tolerance", source=source or f"+-{n} frames")

    def matrix(self) -> np.ndarray:
        m = np.zeros((self.n_queries, self.n_refs), dtype=bool)
        m[self.query_ids, self.ref_ids] = True
        return m

    def lists(self) -> list[list[int]]:
        out: list[list[int]] = [[] for _ in range(self.n_queries)]
        for q, r in zip(self.query_ids.tolist(), self.ref_ids.tolist(), strict=True):
            out[q].append(r)
        return out

    def same_pairs(self, other: GroundTruth) -> bool:
        return (
            (self.n_queries, self.n_refs) == (other.n_queries, other.n_refs)
            and np.array_equal(self.query_ids, other.query_ids)
            and np.array_equal(self.ref_ids, other.ref_ids)
        )

    def to_arrow(self, dataset: str) -> pa.Table:
        return pa.table({
            "dataset": pa.array([dataset] * len(self.query_ids), pa.string()),
            "query_id": pa.array(self.query_ids, pa.int32()),
            "ref_id": pa.array(self.ref_ids, pa.int32()),
        })
