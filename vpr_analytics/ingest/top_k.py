"""Top-K storage (`ingest --top-k K`): each query's K best references, and per-query stats.

In top-K mode `scores` keeps, per technique and query, the K refs first in the order
(similarity desc, ref_id asc) -- the same order as every ranking of the toolkit, so the
stored rows are exactly the first K of the full ranking. `score_stats` records, for every
ingest, the full vector's min, max and count plus the smallest kept similarity
(`kth_similarity`): every ref left out has a similarity <= it, which is what the analyses
need for exact min-max normalisation and for bounds on the values they do not see.

Everything here works in blocks of queries, so the extra memory is a few tens of MB
whatever the matrix size (the caller holds the float32 matrix itself).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from ..errors import VprError
from ..lake import partition_path
from ..schema import schema

BLOCK_CELLS = 1 << 22
"""Matrix cells handled at once (4M cells: ~16 MB of float32, ~50 MB of temporaries)."""


def check_top_k(top_k: int | None) -> None:
    """None (full storage) or a whole number >= 1; anything else is a VprError."""
    if top_k is None:
        return
    if isinstance(top_k, bool) or not isinstance(top_k, int | np.integer):
        raise VprError(f"--top-k must be a whole number of references, got {top_k!r}")
    if top_k < 1:
        raise VprError(f"--top-k must be at least 1 (the number of best references kept per query), got {top_k}")


def query_blocks(n_queries: int, n_refs: int, cells: int = BLOCK_CELLS) -> Iterator[tuple[int, int]]:
    """(start, stop) ranges of queries covering 0..Q-1, about `cells` matrix cells each."""
    step = max(1, cells // max(n_refs, 1))
    for start in range(0, n_queries, step):
        yield start, min(start + step, n_queries)


def _stats(start: int, block: np.ndarray, n_stored: int, kth: np.ndarray) -> dict[str, np.ndarray]:
    n = block.shape[0]
    return {
        "query_id": np.arange(start, start + n, dtype=np.int32),
        "n_refs": np.full(n, block.shape[1], dtype=np.int32),
        "n_stored": np.full(n, n_stored, dtype=np.int32),
        "min_similarity": block.min(axis=1),
        "max_similarity": block.max(axis=1),
        "kth_similarity": kth.astype(np.float32, copy=False),
    }


def _concat(parts: list[dict[str, np.ndarray]]) -> pa.Table:
    return pa.table({name: pa.array(np.concatenate([p[name] for p in parts])) for name in parts[0]})


def score_stats_table(sim: np.ndarray) -> pa.Table:
    """The file columns of `score_stats` for a matrix stored in full (n_stored = R, kth = min)."""
    parts = []
    for start, stop in query_blocks(*sim.shape):
        block = sim[start:stop]
        parts.append(_stats(start, block, sim.shape[1], block.min(axis=1)))
    return _concat(parts)


def top_k_block(block: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(row, ref_id, kth) of the K best refs of each row of `block` (ties: lowest ref id).

    Rows come in (row, ref_id) order; kth is each row's K-th largest similarity. Every
    row keeps exactly min(K, R) refs: those above the K-th value, then as many refs equal
    to it as are needed, lowest ref ids first.
    """
    n, r = block.shape
    k = min(k, r)
    if k == r:
        rows, refs = np.nonzero(np.ones_like(block, dtype=bool))
        return rows, refs, block.min(axis=1)
    kth = np.partition(block, r - k, axis=1)[:, r - k]
    above = block > kth[:, None]
    need = k - above.sum(axis=1)
    tied = block == kth[:, None]
    keep = above | (tied & (np.cumsum(tied, axis=1, dtype=np.int32) <= need[:, None]))
    rows, refs = np.nonzero(keep)
    return rows, refs, kth


def top_k_tables(sim: np.ndarray, k: int) -> tuple[pa.Table, pa.Table]:
    """(`scores` file columns with each query's K best refs, `score_stats` file columns)."""
    check_top_k(k)
    kept, stats = [], []
    n_stored = min(k, sim.shape[1])
    for start, stop in query_blocks(*sim.shape):
        block = sim[start:stop]
        rows, refs, kth = top_k_block(block, k)
        kept.append({
            "query_id": (rows + start).astype(np.int32),
            "ref_id": refs.astype(np.int32),
            "similarity": block[rows, refs],
        })
        stats.append(_stats(start, block, n_stored, kth))
    return _concat(kept), _concat(stats)


def write_full_scores(root: Path, sim: np.ndarray, partition: dict[str, str]) -> None:
    """Write the whole matrix as a `scores` partition of the scratch lake `root`, block by block.

    Only the ingest's outcome pass reads it (so outcomes see every reference); it is never
    committed.
    """
    spec = schema("scores")
    folder = root / partition_path(spec, partition)
    folder.mkdir(parents=True, exist_ok=True)
    file_schema = spec.arrow_schema(with_partitions=False)
    r = sim.shape[1]
    try:
        with pq.ParquetWriter(folder / "part-0.parquet", file_schema) as writer:
            for start, stop in query_blocks(*sim.shape):
                n = stop - start
                writer.write_table(pa.table({
                    "query_id": pa.array(np.repeat(np.arange(start, stop, dtype=np.int32), r)),
                    "ref_id": pa.array(np.tile(np.arange(r, dtype=np.int32), n)),
                    "similarity": pa.array(sim[start:stop].reshape(-1)),
                }, schema=file_schema), row_group_size=1 << 20)
    except OSError as exc:
        raise VprError(f"cannot write {folder}: {exc.strerror or exc}") from None


def write_scratch_ground_truth(root: Path, gt: pa.Table, dataset: str) -> None:
    """The GT beside the full scores in the scratch lake `root` (the outcome pass joins it)."""
    spec = schema("ground_truth")
    folder = root / partition_path(spec, {"dataset": dataset})
    folder.mkdir(parents=True, exist_ok=True)
    cols = [c.name for c in spec.file_columns]
    try:
        pq.write_table(gt.select(cols).cast(spec.arrow_schema(with_partitions=False)), folder / "part-0.parquet")
    except OSError as exc:
        raise VprError(f"cannot write {folder}: {exc.strerror or exc}") from None
