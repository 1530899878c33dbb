"""Top-K storage (`ingest --top-k K`): each query's K best references, and per-query stats.

In top-K mode `scores` keeps, per technique and query, the K refs first in the order
(similarity desc, ref_id asc) -- the same order as every ranking of the toolkit, so the
stored rows are exactly the first K of the full ranking. `score_stats` records, for every
ingest, the full vector's min, max and count plus the smallest kept similarity
(`kth_similarity`): every ref left out has a similarity <= it, which is what the analyses
need for exact min-max normalisation and for bounds on the values they do not see.

Everything here works in blocks of queries, so the extra memory is a few tens of MB
whatever the matrix size (the caller holds the float32 matrix itself): top-K ingest never
builds the Q x R rows of the full `scores` table, and computes the outcomes (which must see
every reference) from the matrix directly.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pyarrow as pa

from ..errors import VprError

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


def query_blocks(n_queries: int, n_refs: int, cells: int | None = None) -> Iterator[tuple[int, int]]:
    """(start, stop) ranges of queries covering 0..Q-1, about `cells` (default BLOCK_CELLS) cells each."""
    step = max(1, (BLOCK_CELLS if cells is None else cells) // max(n_refs, 1))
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
        # docs/methods.md §12 (zscore): over the FULL vector, so exact whatever is stored
        "mean_similarity": block.mean(axis=1, dtype=np.float64),
        "sd_similarity": block.std(axis=1, dtype=np.float64),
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


def outcomes_table(sim: np.ndarray, gt_query_ids: np.ndarray, gt_ref_ids: np.ndarray) -> pa.Table:
    """The file columns of `outcomes` for one full matrix, computed in numpy, block by block.

    The same definitions as sql/outcomes/outcomes.sql (which computes them in full storage;
    tests/test_topk.py checks the two agree): top-1 = first maximum (ties to the lowest
    ref id), top-2 score = max over the other refs (null when R = 1), correct = top-1 in
    GT(q), first_correct_rank = 1 + refs ranked above the best-ranked GT ref in the order
    (similarity desc, ref_id asc), null for an empty GT. Top-K ingest uses it so that
    outcomes see every reference without writing or scanning the full matrix again.
    """
    n_q, n_r = sim.shape
    gq = np.asarray(gt_query_ids, dtype=np.int64)
    gr = np.asarray(gt_ref_ids, dtype=np.int64)
    parts = []
    for start, stop in query_blocks(n_q, n_r):
        block = sim[start:stop]
        n = stop - start
        rows = np.arange(n)
        top1 = block.argmax(axis=1)
        top1_score = block[rows, top1]
        if n_r > 1:
            rest = block.copy()
            rest[rows, top1] = -np.inf
            top2 = pa.array(rest.max(axis=1))
            del rest
        else:
            top2 = pa.nulls(n, pa.float32())
        mask = np.zeros(block.shape, dtype=bool)
        sel = (gq >= start) & (gq < stop)
        mask[gq[sel] - start, gr[sel]] = True
        has_gt = mask.any(axis=1)
        best = np.where(mask, block, -np.inf).argmax(axis=1)  # best-ranked GT ref: first max
        best_sim = block[rows, best]
        above = (block > best_sim[:, None]).sum(axis=1) + (
            (block == best_sim[:, None]) & (np.arange(n_r) < best[:, None])).sum(axis=1)
        parts.append(pa.table({
            "query_id": pa.array(np.arange(start, stop, dtype=np.int32)),
            "top1_ref_id": pa.array(top1.astype(np.int32)),
            "top1_score": pa.array(top1_score),
            "top2_score": top2,
            "correct": pa.array(mask[rows, top1]),
            "first_correct_rank": pa.array((1 + above).astype(np.int32), mask=~has_gt),
        }))
    return pa.concat_tables(parts)
