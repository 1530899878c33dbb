"""What a numpy or loop baseline reads from the lake: plain Parquet reads into arrays (SPEC 10).

Each baseline starts where our SQL starts, from the lake's Parquet files (OS cache warm),
and reads only the columns it needs, with pyarrow, straight into numpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from vpr_analytics.lake import Lake


@dataclass
class Outcomes:
    """One technique's per-query outcomes, indexed by query id."""

    top1_ref_id: np.ndarray
    top1_score: np.ndarray
    correct: np.ndarray
    first_correct_rank: np.ndarray  # 0 where GT is empty


def _files(lake: Lake, table: str, dataset: str, technique: str | None = None) -> list[str]:
    prefix = f"{table}/dataset={dataset}/" + (f"technique={technique}/" if technique else "")
    return [str(lake.root / f) for f in lake.manifest().table_files(table) if f.startswith(prefix)]


def _read(lake: Lake, table: str, dataset: str, columns: list[str], technique: str | None = None) -> pa.Table:
    files = _files(lake, table, dataset, technique)
    return pa.concat_tables([pq.read_table(f, columns=columns) for f in files])


def techniques(lake: Lake, dataset: str) -> list[str]:
    return lake.partition_values("scores", "technique", dataset=dataset)


def shape(lake: Lake, dataset: str) -> tuple[int, int]:
    row = _read(lake, "datasets", dataset, ["n_queries", "n_refs"]).to_pylist()[0]
    return int(row["n_queries"]), int(row["n_refs"])


def similarity(lake: Lake, dataset: str, technique: str, q: int, r: int) -> np.ndarray:
    """The dense Q x R float32 matrix of one technique (cells placed by query_id, ref_id)."""
    tab = _read(lake, "scores", dataset, ["query_id", "ref_id", "similarity"], technique)
    s = np.empty((q, r), np.float32)
    s[tab.column("query_id").to_numpy(), tab.column("ref_id").to_numpy()] = tab.column("similarity").to_numpy()
    return s


def similarities(lake: Lake, dataset: str, names: list[str], q: int, r: int) -> dict[str, np.ndarray]:
    return {t: similarity(lake, dataset, t, q, r) for t in names}


def gt_pairs(lake: Lake, dataset: str) -> tuple[np.ndarray, np.ndarray]:
    tab = _read(lake, "ground_truth", dataset, ["query_id", "ref_id"])
    return tab.column("query_id").to_numpy(), tab.column("ref_id").to_numpy()


def gt_matrix(lake: Lake, dataset: str, q: int, r: int) -> np.ndarray:
    g = np.zeros((q, r), bool)
    qi, ri = gt_pairs(lake, dataset)
    g[qi, ri] = True
    return g


def gt_lists(lake: Lake, dataset: str, q: int) -> list[list[int]]:
    out: list[list[int]] = [[] for _ in range(q)]
    for qi, ri in zip(*gt_pairs(lake, dataset), strict=True):
        out[int(qi)].append(int(ri))
    return out


def outcomes(lake: Lake, dataset: str, names: list[str], q: int) -> dict[str, Outcomes]:
    """The stored outcomes of each technique (what complementarity, SwitchHit and MPF read)."""
    out = {}
    for t in names:
        tab = _read(lake, "outcomes", dataset, ["query_id", "top1_ref_id", "top1_score", "correct",
                                                "first_correct_rank"], t)
        qi = tab.column("query_id").to_numpy()
        o = Outcomes(np.empty(q, np.int32), np.empty(q, np.float32), np.empty(q, bool), np.zeros(q, np.int32))
        o.top1_ref_id[qi] = tab.column("top1_ref_id").to_numpy()
        o.top1_score[qi] = tab.column("top1_score").to_numpy()
        o.correct[qi] = tab.column("correct").to_numpy(zero_copy_only=False)
        o.first_correct_rank[qi] = tab.column("first_correct_rank").fill_null(0).to_numpy()
        out[t] = o
    return out
