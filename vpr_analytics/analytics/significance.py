"""Significance of a difference between two systems on the same queries (docs/methods.md §7, thesis eq. 6.11).

`Z = (N_sf - N_fs) / sqrt(N_sf + N_fs)`, signed (positive: the first system is better), with
the exact two-sided binomial p-value of N_sf successes in N_sf + N_fs trials at 0.5. Works
for any pair of per-query outcome columns: techniques, voting schemes, SwitchHit vs members.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import polars as pl
from scipy.stats import binomtest

from ..engine import Engine
from ..errors import VprError

Z_CRITICAL = 1.96  # |Z| >= 1.96: significant at the 95 % level (two-sided)
PAIR_COLUMNS = ["first", "second", "n_first_only", "n_second_only", "z", "p_value", "significant"]
INPUT_VIEW = "system_outcomes"


def mcnemar_z(n_first_only: np.ndarray | int, n_second_only: np.ndarray | int) -> np.ndarray:
    """Signed Z of docs/methods.md §7, element-wise. Edge rule (the only one): Z = 0 when both counts are 0."""
    sf = np.asarray(n_first_only, dtype=np.float64)
    fs = np.asarray(n_second_only, dtype=np.float64)
    total = sf + fs
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (sf - fs) / np.sqrt(total)
    return np.where(total > 0, z, 0.0)


def binomial_p(n_first_only: int, n_second_only: int) -> float:
    """Exact two-sided binomial p of N_sf in N_sf + N_fs trials at 0.5; 1.0 when both are 0."""
    n = int(n_first_only) + int(n_second_only)
    if n == 0:
        return 1.0
    return float(binomtest(int(n_first_only), n, 0.5).pvalue)


def mcnemar_from_counts(n_first_only: int, n_second_only: int) -> dict[str, Any]:
    """The docs/methods.md §7 record from the two discordant counts."""
    z = float(mcnemar_z(n_first_only, n_second_only))
    return {
        "n_first_only": int(n_first_only),
        "n_second_only": int(n_second_only),
        "z": z,
        "p_value": binomial_p(n_first_only, n_second_only),
        "significant": bool(abs(z) >= Z_CRITICAL),
    }


def mcnemar(first_correct: Any, second_correct: Any) -> dict[str, Any]:
    """McNemar-like comparison of two aligned boolean arrays (one entry per query).

    Returns dict(n_first_only, n_second_only, z, p_value, significant).
    """
    a = np.asarray(first_correct)
    b = np.asarray(second_correct)
    if a.shape != b.shape or a.ndim != 1:
        raise VprError(f"mcnemar needs two aligned 1-D outcome arrays, got shapes {a.shape} and {b.shape}")
    if a.dtype != bool or b.dtype != bool:
        if not (np.isin(a, (0, 1)).all() and np.isin(b, (0, 1)).all()):
            raise VprError("mcnemar needs boolean (or 0/1) per-query outcomes")
        a, b = a.astype(bool), b.astype(bool)
    return mcnemar_from_counts(int(np.sum(a & ~b)), int(np.sum(b & ~a)))


def _check_long_frame(outcomes: pl.DataFrame) -> pl.DataFrame:
    missing = [c for c in ("system", "query_id", "correct") if c not in outcomes.columns]
    if missing:
        raise VprError(f"mcnemar_pairs: outcome frame lacks column(s) {missing} (needs system, query_id, correct)")
    frame = outcomes.select(
        pl.col("system").cast(pl.String), pl.col("query_id").cast(pl.Int64), pl.col("correct").cast(pl.Boolean)
    )
    if frame.null_count().sum_horizontal().item():
        raise VprError("mcnemar_pairs: outcome frame has null system, query_id or correct values")
    if frame.select("system", "query_id").is_duplicated().any():
        dup = frame.filter(frame.select("system", "query_id").is_duplicated()).row(0, named=True)
        raise VprError(f"mcnemar_pairs: more than one outcome for system {dup['system']!r}, query {dup['query_id']}")
    return frame


def pair_counts(engine: Engine, outcomes: pl.DataFrame, systems: list[str] | None = None) -> pl.DataFrame:
    """Discordant counts per ordered pair (SQL significance/mcnemar_counts), every pair present."""
    frame = _check_long_frame(outcomes)
    present = frame["system"].unique().sort().to_list()
    if systems is None:
        systems = present
    else:
        unknown = [s for s in systems if s not in present]
        if unknown:
            raise VprError(f"mcnemar_pairs: system(s) {unknown} not in the outcomes; it has: {', '.join(present)}")
        frame = frame.filter(pl.col("system").is_in(systems))
    if len(systems) < 2:
        raise VprError(f"McNemar needs at least two systems, got {len(systems)}: {', '.join(systems) or 'none'}")
    engine.register(INPUT_VIEW, frame)
    counts = engine.sql("significance/mcnemar_counts")
    order = pl.DataFrame(
        {"first": [a for a in systems for b in systems if a != b], "second": [b for a in systems for b in systems if a != b]}
    )
    return order.join(counts, on=["first", "second"], how="left", maintain_order="left").with_columns(
        pl.col(c).fill_null(0) for c in ("n_first_only", "n_second_only", "n_both", "n_neither", "n_queries")
    )


def mcnemar_pairs(engine: Engine, outcomes: pl.DataFrame, systems: list[str] | None = None) -> pl.DataFrame:
    """docs/methods.md §7 for every ordered pair of distinct systems of a long frame (system, query_id, correct).

    Pairs are compared on the queries both systems answered. Rows follow `systems` (default:
    sorted names), first-major; columns first, second, n_first_only, n_second_only, z,
    p_value, significant.
    """
    counts = pair_counts(engine, outcomes, systems)
    sf = counts["n_first_only"].to_numpy()
    fs = counts["n_second_only"].to_numpy()
    z = mcnemar_z(sf, fs)
    p = np.array([binomial_p(a, b) for a, b in zip(sf.tolist(), fs.tolist(), strict=True)], dtype=np.float64)
    return counts.select("first", "second", "n_first_only", "n_second_only").with_columns(
        pl.Series("z", z, dtype=pl.Float64),
        pl.Series("p_value", p, dtype=pl.Float64),
        pl.Series("significant", np.abs(z) >= Z_CRITICAL, dtype=pl.Boolean),
    )


def technique_outcomes(engine: Engine, dataset: str, techniques: list[str] | None = None) -> pl.DataFrame:
    """The long frame (system, query_id, correct) of a dataset's techniques, from `outcomes`."""
    frame = engine.query(
        "SELECT technique AS system, query_id, correct FROM outcomes WHERE dataset = $dataset ORDER BY technique, query_id",
        {"dataset": dataset},
    )
    if techniques is not None:
        frame = frame.filter(pl.col("system").is_in(techniques))
    return frame
