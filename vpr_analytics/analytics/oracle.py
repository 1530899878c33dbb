"""k-way oracle subsets (docs/methods.md §2, beyond the thesis): accuracy of the union of k techniques' correct sets.

The queries x techniques outcome matrix comes from SQL (complementarity/oracle_matrix); each
technique's column is packed into a bitset (numpy.packbits), so the union of a subset is a
bitwise OR and its size a popcount, for all candidate subsets at once: the one implementation
of the oracle union (`union_counts`), for one subset (`oracle_accuracy`) as for the search. The best subsets of
size k are found exhaustively when C(n, k) is small enough, else by greedy selection (a beam
of width `top`: width 1 is plain greedy).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..settings.analyses import MAX_EXHAUSTIVE as MAX_EXHAUSTIVE
from ..settings.analyses import ORACLE_METHODS, OracleSettings

METHODS = ORACLE_METHODS
COLUMNS = ["rank", "techniques", "size", "n_correct", "n_queries", "oracle_accuracy", "marginal_gains", "method"]
_POPCOUNT = np.array([bin(i).count("1") for i in range(256)], dtype=np.int64)


def outcome_matrix(engine: Engine, dataset: str, techniques: list[str] | None = None) -> tuple[np.ndarray, list[str]]:
    """The boolean queries x techniques matrix of `dataset` (columns: technique names, sorted)."""
    long = engine.sql("complementarity/oracle_matrix", dataset=dataset)
    known = long["technique"].unique().sort().to_list()
    if not known:
        raise VprError(f"dataset {dataset} has no outcomes")
    if techniques is not None:
        unknown = [t for t in techniques if t not in known]
        if unknown:
            raise VprError(f"unknown technique(s) {', '.join(unknown)} in dataset {dataset}; it has: {', '.join(known)}")
        known = list(techniques)
        long = long.filter(pl.col("technique").is_in(known))
    wide = long.pivot(on="technique", index="query_id", values="correct").sort("query_id")
    matrix = wide.select(known).fill_null(False).to_numpy().astype(bool)
    return matrix, known


def popcount(bits: np.ndarray) -> np.ndarray:
    """Number of set bits along the last axis of a packed uint8 array."""
    return _POPCOUNT[bits].sum(axis=-1)


def union_counts(packed: np.ndarray, subsets: np.ndarray) -> np.ndarray:
    """|union of the correct sets| for each row of `subsets` (S x k technique indices)."""
    return popcount(np.bitwise_or.reduce(packed[subsets], axis=1))


def greedy_order(packed: np.ndarray, members: list[int]) -> tuple[list[int], list[int]]:
    """`members` in greedy order (most new queries first; ties: lower index) and each one's gain."""
    remaining = list(members)
    covered = np.zeros(packed.shape[1], dtype=np.uint8)
    order: list[int] = []
    gains: list[int] = []
    base = 0
    while remaining:
        counts = popcount(covered | packed[remaining])
        best = int(np.argmax(counts))  # first maximum: lowest index among ties
        order.append(remaining.pop(best))
        gains.append(int(counts[best]) - base)
        base = int(counts[best])
        covered |= packed[order[-1]]
    return order, gains


def _exhaustive(packed: np.ndarray, k: int, top: int) -> list[tuple[int, ...]]:
    n = packed.shape[0]
    subsets = np.array(list(itertools.combinations(range(n), k)), dtype=np.int64).reshape(-1, k)
    counts = union_counts(packed, subsets)
    order = np.lexsort((np.arange(len(subsets)), -counts))  # most correct; ties: lexicographic subset
    return [tuple(int(i) for i in subsets[j]) for j in order[:top]]


def _greedy(packed: np.ndarray, k: int, top: int) -> list[tuple[int, ...]]:
    n = packed.shape[0]
    beam: list[tuple[int, ...]] = [()]
    for _ in range(k):
        candidates: dict[tuple[int, ...], None] = {}
        for state in beam:
            for t in range(n):
                if t not in state:
                    candidates.setdefault(tuple(sorted((*state, t))), None)
        subsets = np.array(list(candidates), dtype=np.int64)
        counts = union_counts(packed, subsets)
        order = np.lexsort((np.arange(len(subsets)), -counts))
        beam = [tuple(int(i) for i in subsets[j]) for j in order[:top]]
    return beam


def best_subsets(
    matrix: np.ndarray, names: list[str], k: int, *, top: int = OracleSettings.top, method: str = OracleSettings.method,
    max_exhaustive: int = MAX_EXHAUSTIVE,
) -> pl.DataFrame:
    """The `top` best subsets of size `k` of the columns of the boolean Q x n `matrix`.

    Ranked by n_correct (descending); ties by the subset's column indices, lexicographically.
    `method` "auto" is exhaustive when C(n, k) <= `max_exhaustive`, else greedy (a beam of
    width `top` over growing subsets, which may miss the optimum). Each subset lists its
    techniques in greedy order with the accuracy each one adds (marginal_gains).
    """
    q, n = matrix.shape
    if method not in METHODS:
        raise VprError(f"unknown oracle method {method!r}; choose one of {', '.join(METHODS)}")
    if not 1 <= k <= n:
        raise VprError(f"--size must be between 1 and the {n} techniques, got {k}")
    if top < 1:
        raise VprError(f"--top must be at least 1, got {top}")
    if q == 0:
        raise VprError("the outcome matrix has no queries")
    if method == "auto":
        method = "exhaustive" if math.comb(n, k) <= max_exhaustive else "greedy"
    packed = np.packbits(matrix.T.astype(bool), axis=1)  # n x ceil(Q / 8)
    subsets = _exhaustive(packed, k, top) if method == "exhaustive" else _greedy(packed, k, top)
    rows = []
    for rank, subset in enumerate(subsets, start=1):
        order, gains = greedy_order(packed, list(subset))
        n_correct = sum(gains)
        rows.append({
            "rank": rank,
            "techniques": [names[i] for i in order],
            "size": k,
            "n_correct": n_correct,
            "n_queries": q,
            "oracle_accuracy": n_correct / q,
            "marginal_gains": [g / q for g in gains],
            "method": method,
        })
    return pl.DataFrame(rows, schema={
        "rank": pl.Int32, "techniques": pl.List(pl.String), "size": pl.Int32, "n_correct": pl.Int64,
        "n_queries": pl.Int64, "oracle_accuracy": pl.Float64, "marginal_gains": pl.List(pl.Float64),
        "method": pl.String,
    })


def oracle_subsets(
    engine: Engine, dataset: str, k: int, *, top: int = OracleSettings.top, techniques: list[str] | None = None,
    method: str = OracleSettings.method, max_exhaustive: int = MAX_EXHAUSTIVE,
) -> pl.DataFrame:
    """Best k-way oracle subsets of a dataset's techniques (see `best_subsets`)."""
    matrix, names = outcome_matrix(engine, dataset, techniques)
    return best_subsets(matrix, names, k, top=top, method=method, max_exhaustive=max_exhaustive)


def oracle_accuracy(engine: Engine, dataset: str, techniques: list[str]) -> dict[str, float]:
    """Accuracy of the union of `techniques`' correct sets: n_correct = queries at least one of
    them gets right, n_queries = the queries any of them answers, oracle_accuracy = their ratio.
    The same bitset union (`union_counts`) as the subset search, so the two never disagree."""
    if not techniques:
        raise VprError("an oracle needs at least one technique")
    members = list(dict.fromkeys(techniques))
    matrix, names = outcome_matrix(engine, dataset, members)
    packed = np.packbits(matrix.T.astype(bool), axis=1)
    n_correct = int(union_counts(packed, np.arange(len(names), dtype=np.int64).reshape(1, -1))[0])
    q = matrix.shape[0]
    return {"n_correct": n_correct, "n_queries": q, "oracle_accuracy": n_correct / q if q else float("nan")}
