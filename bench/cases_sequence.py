"""Sequence matching at scale (docs/methods.md §13): Nordland 3576 x 3576, L = 11, 3 velocities.

Ours: `seq_matrix` (sql/sequence/*.sql on DuckDB over the lake, in blocks of queries; Python
holds only the Q x R float32 result). The numpy twin reads the technique's matrix from the
lake and computes the same formula with shifted-array sums (bench/ref_numpy.py
`seq_scores_shifted`, float64). Both are checked equal (1e-6, the same top-1 on every query
without a near tie) before timing. The process's peak RSS is recorded after each contender
(DuckDB runs in-process, so its memory counts).
"""

from __future__ import annotations

import resource

import numpy as np

from vpr_analytics.analytics import sequence
from vpr_analytics.engine import Engine
from vpr_analytics.lake import Lake

from . import lakeio
from . import ref_numpy as rn
from .data import nordland_lake
from .harness import Row, compare, pick, shape

LENGTH = 11
VELOCITIES = (0.8, 1.0, 1.25)
NORMALISE = "minmax"


def _peak_gib() -> float:
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20, 2)


def check_same(ours: np.ndarray, twin: np.ndarray) -> None:
    if ours.shape != twin.shape:
        raise AssertionError(f"shapes {ours.shape} != {twin.shape}")
    diff = float(np.abs(ours.astype(np.float64) - twin).max())
    if diff > 1e-6:
        raise AssertionError(f"seq_S differs from the numpy twin by {diff}")
    rows = np.arange(twin.shape[0])
    top = twin.argmax(axis=1)
    gap = twin[rows, top][:, None] - twin
    gap[rows, top] = np.inf
    clear = gap.min(axis=1) > 1e-6
    if (ours.argmax(axis=1)[clear] != top[clear]).any():
        raise AssertionError("top-1 differs from the numpy twin")


def seqmatch_case(lake: Lake, dataset: str, technique: str, how: str) -> list[Row]:
    q, r = lakeio.shape(lake, dataset)
    eng = Engine(lake.root)
    src = sequence.check_sequence_source(eng, dataset, technique)
    peaks: dict[str, float] = {}

    def ours() -> np.ndarray:
        out = sequence.seq_matrix(eng, src, LENGTH, VELOCITIES, NORMALISE)
        peaks["ours"] = _peak_gib()
        return out

    def twin() -> np.ndarray:
        s = lakeio.similarity(lake, dataset, technique, q, r)
        out = rn.seq_scores_shifted(s, LENGTH, VELOCITIES, NORMALISE)
        peaks["numpy"] = _peak_gib()
        return out

    rows = compare(f"seqmatch L={LENGTH} |V|={len(VELOCITIES)}", shape(dataset, q, r, 1, technique=technique),
                   ours, {"numpy": twin}, repeat=pick(3, 1), check=check_same, extra={"lake": how})
    eng.close()
    for row in rows:
        row.extra["process_peak_rss_gib_after_ours"] = peaks.get("ours")
        row.extra["process_peak_rss_gib_after_numpy"] = peaks.get("numpy")
    return rows


def bench_seqmatch_nordland() -> list[Row]:
    lake, how = nordland_lake()
    return [] if lake is None else seqmatch_case(lake, "nordland", "hog", how)
