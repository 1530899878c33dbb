"""Significance of a difference between two systems on the same queries (docs/methods.md §7).

The one place where Z, the exact p, Holm's correction and Wilson intervals are computed;
the counts they start from come from one SQL statistic, `significance/discordant_counts`
(over a long frame of per-query outcomes and the list of pairs to compare; the leaderboard's
rows count the same way, `leaderboard/rows`).

- `Z = (N_sf - N_fs) / sqrt(N_sf + N_fs)`, signed (positive: the first system is better), 0
  when both counts are 0; `z_significant` = |Z| >= 1.96 (the thesis's rule, kept for comparison).
- `p`: the exact two-sided binomial p of N_sf successes in N_sf + N_fs trials at 0.5 (equal to
  scipy.stats.binomtest), 1 when both counts are 0. It decides `significant` (p < 0.05).
- A family of comparisons shown together is Holm-corrected (`p_holm`), and then `significant`
  uses p_holm.
- Pairs are unordered: a family lists each pair once, first = the better system; against a
  named reference, first = the system compared and second = the reference.
- Accuracy intervals: the Wilson score 95 % interval of n_correct / n_queries.

scipy is imported inside the functions that need it, so importing this module stays cheap.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import polars as pl

from ..engine import Engine
from ..errors import VprError

ALPHA = 0.05  # significant = p (or p_holm) < ALPHA
Z_CRITICAL = 1.96  # z_significant = |Z| >= 1.96 (the thesis's rule)
CONFIDENCE = 0.95  # Wilson interval of an accuracy
PAIR_COLUMNS = ["first", "second", "n_first_only", "n_second_only", "z", "p_value", "p_holm", "significant",
                "z_significant"]
INPUT = "paired_outcomes"  # the input of significance/discordant_counts: the long frame (system, query_id, correct)
PAIRS = "comparison_pairs"  # its other input: the (first, second) pairs to count
COUNT_COLUMNS = ("n_first_only", "n_second_only", "n_both", "n_neither", "n_queries")


# --- the statistics, element-wise -------------------------------------------------------------------

def mcnemar_z(n_first_only: Any, n_second_only: Any) -> np.ndarray:
    """Signed Z, element-wise. Edge rule (the only one): Z = 0 when both counts are 0."""
    sf = np.asarray(n_first_only, dtype=np.float64)
    fs = np.asarray(n_second_only, dtype=np.float64)
    total = sf + fs
    with np.errstate(divide="ignore", invalid="ignore"):
        z = (sf - fs) / np.sqrt(total)
    return np.where(total > 0, z, 0.0)


def binomial_p(n_first_only: Any, n_second_only: Any) -> np.ndarray:
    """Exact two-sided binomial p of N_sf in N_sf + N_fs trials at 0.5, element-wise; 1 where both are 0.

    At 0.5 the binomial is symmetric, so scipy.stats.binomtest's two-sided p (the outcomes no
    more likely than the one observed) is min(1, 2 P(X <= min(k, n - k))).
    """
    from scipy.stats import binom

    sf = np.asarray(n_first_only, dtype=np.int64)
    fs = np.asarray(n_second_only, dtype=np.int64)
    n = sf + fs
    tail = binom.cdf(np.minimum(sf, fs), np.maximum(n, 1), 0.5)
    return np.where(n > 0, np.minimum(1.0, 2.0 * tail), 1.0).astype(np.float64)


def holm(p_values: Any) -> np.ndarray:
    """Holm's step-down adjustment of a family of p-values (NaN entries are not in the family).

    Sorted ascending, p_(i) -> min(1, max_{j <= i} (m - j + 1) p_(j)); tied p-values get the
    same adjusted value, so the result does not depend on the order of ties.
    """
    p = np.asarray(p_values, dtype=np.float64)
    out = np.full(p.shape, np.nan)
    keep = ~np.isnan(p)
    values = p[keep]
    m = values.size
    if m == 0:
        return out
    order = np.argsort(values, kind="stable")
    scaled = (m - np.arange(m)) * values[order]
    adjusted = np.minimum(1.0, np.maximum.accumulate(scaled))
    ranked = np.empty(m)
    ranked[order] = adjusted
    out[keep] = ranked
    return out


def wilson(n_correct: Any, n_queries: Any, confidence: float = CONFIDENCE) -> tuple[np.ndarray, np.ndarray]:
    """Wilson score interval (low, high) of n_correct / n_queries, element-wise; NaN where n = 0.

    The same formula as scipy.stats.binomtest(k, n).proportion_ci(method="wilson"):
    centre (2np + z^2) / (2(n + z^2)), half-width z sqrt(z^2 + 4np(1 - p)) / (2(n + z^2)),
    with low = 0 at k = 0 and high = 1 at k = n.
    """
    from scipy.special import ndtri

    k = np.asarray(n_correct, dtype=np.float64)
    n = np.asarray(n_queries, dtype=np.float64)
    z = float(ndtri(0.5 + 0.5 * confidence))
    with np.errstate(divide="ignore", invalid="ignore"):
        p = k / n
        denom = 2.0 * (n + z * z)
        centre = (2.0 * n * p + z * z) / denom
        half = z * np.sqrt(z * z + 4.0 * n * p * (1.0 - p)) / denom
    # as scipy: exactly 0 (1) at k = 0 (k = n), where the formula gives it up to rounding
    low = np.where(n > 0, np.where(k == 0, 0.0, np.maximum(centre - half, 0.0)), np.nan)
    high = np.where(n > 0, np.where(k == n, 1.0, np.minimum(centre + half, 1.0)), np.nan)
    return low, high


# --- the same on frames -------------------------------------------------------------------------------

def with_significance(frame: pl.DataFrame, *, first_only: str = "n_first_only", second_only: str = "n_second_only",
                      p_name: str = "p", family: bool = True, in_family: pl.Series | None = None,
                      prefix: str = "") -> pl.DataFrame:
    """Append z, p (named `p_name`), p_holm (when `family`), significant and z_significant.

    `significant` is p_holm < 0.05 in a family, p < 0.05 otherwise. `in_family` (booleans)
    leaves rows out of the Holm family (e.g. the reference compared with itself): their
    p_holm is their p. `prefix` names the columns `<prefix>z`, `<prefix>p`, ... (several
    references in one table).
    """
    sf = frame[first_only].to_numpy()
    fs = frame[second_only].to_numpy()
    z = mcnemar_z(sf, fs)
    p = binomial_p(sf, fs)
    columns = [pl.Series(f"{prefix}z", z, dtype=pl.Float64), pl.Series(f"{prefix}{p_name}", p, dtype=pl.Float64)]
    decided = p
    if family:
        mask = np.ones(p.shape, bool) if in_family is None else in_family.to_numpy().astype(bool)
        adjusted = p.copy()
        adjusted[mask] = holm(p[mask])
        columns.append(pl.Series(f"{prefix}p_holm", adjusted, dtype=pl.Float64))
        decided = adjusted
    columns += [pl.Series(f"{prefix}significant", decided < ALPHA, dtype=pl.Boolean),
                pl.Series(f"{prefix}z_significant", np.abs(z) >= Z_CRITICAL, dtype=pl.Boolean)]
    return frame.with_columns(columns)


def with_wilson(frame: pl.DataFrame, *, n_correct: str = "n_correct", n_queries: str = "n_queries",
                after: str | None = "accuracy") -> pl.DataFrame:
    """Append accuracy_low and accuracy_high (Wilson 95 %), placed right after `after` when given."""
    low, high = wilson(frame[n_correct].to_numpy(), frame[n_queries].to_numpy())
    out = frame.with_columns(pl.Series("accuracy_low", low, dtype=pl.Float64),
                             pl.Series("accuracy_high", high, dtype=pl.Float64))
    if after is None or after not in frame.columns:
        return out
    cols = [c for c in frame.columns if c not in ("accuracy_low", "accuracy_high")]
    at = cols.index(after) + 1
    return out.select([*cols[:at], "accuracy_low", "accuracy_high", *cols[at:]])


# --- one pair ---------------------------------------------------------------------------------------

def mcnemar_from_counts(n_first_only: int, n_second_only: int) -> dict[str, Any]:
    """The record of one comparison (no family): n_first_only, n_second_only, z, p_value,
    significant (p < 0.05), z_significant (|Z| >= 1.96)."""
    z = float(mcnemar_z(n_first_only, n_second_only))
    p = float(binomial_p(n_first_only, n_second_only))
    return {"n_first_only": int(n_first_only), "n_second_only": int(n_second_only), "z": z, "p_value": p,
            "significant": bool(p < ALPHA), "z_significant": bool(abs(z) >= Z_CRITICAL)}


def mcnemar(first_correct: Any, second_correct: Any) -> dict[str, Any]:
    """McNemar-like comparison of two aligned boolean arrays (one entry per query); see
    `mcnemar_from_counts` for the record."""
    a = np.asarray(first_correct)
    b = np.asarray(second_correct)
    if a.shape != b.shape or a.ndim != 1:
        raise VprError(f"mcnemar needs two aligned 1-D outcome arrays, got shapes {a.shape} and {b.shape}")
    if a.dtype != bool or b.dtype != bool:
        if not (np.isin(a, (0, 1)).all() and np.isin(b, (0, 1)).all()):
            raise VprError("mcnemar needs boolean (or 0/1) per-query outcomes")
        a, b = a.astype(bool), b.astype(bool)
    return mcnemar_from_counts(int(np.sum(a & ~b)), int(np.sum(b & ~a)))


# --- families over a long frame (system, query_id, correct) -------------------------------------------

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


def _checked(outcomes: pl.DataFrame, systems: Sequence[str] | None, minimum: int = 2) -> tuple[pl.DataFrame, list[str]]:
    """The checked frame (restricted to `systems`) and the systems, in order."""
    frame = _check_long_frame(outcomes)
    present = frame["system"].unique().sort().to_list()
    if systems is None:
        chosen = present
    else:
        chosen = list(dict.fromkeys(systems))
        unknown = [s for s in chosen if s not in present]
        if unknown:
            raise VprError(f"mcnemar_pairs: system(s) {unknown} not in the outcomes; it has: {', '.join(present)}")
        frame = frame.filter(pl.col("system").is_in(chosen))
    if len(chosen) < minimum:
        raise VprError(f"McNemar needs at least two systems, got {len(chosen)}: {', '.join(chosen) or 'none'}")
    return frame, chosen


def discordant_counts(engine: Engine, outcomes: pl.DataFrame, pairs: pl.DataFrame) -> pl.DataFrame:
    """The counts of SQL significance/discordant_counts for each (first, second) row of `pairs`,
    in that order (a pair sharing no query gets zeros); `outcomes` is (system, query_id, correct)."""
    order = pairs.select(pl.col("first").cast(pl.String), pl.col("second").cast(pl.String))
    counts = engine.sql("significance/discordant_counts", inputs={INPUT: outcomes, PAIRS: order.unique()})
    return order.join(counts, on=["first", "second"], how="left", maintain_order="left").with_columns(
        pl.col(c).fill_null(0) for c in COUNT_COLUMNS)


def pair_counts(engine: Engine, outcomes: pl.DataFrame, systems: Sequence[str] | None = None) -> pl.DataFrame:
    """Discordant counts per ordered pair, every pair present, first-major in the order of
    `systems` (default: sorted names)."""
    frame, chosen = _checked(outcomes, systems)
    order = pl.DataFrame({"first": [a for a in chosen for b in chosen if a != b],
                          "second": [b for a in chosen for b in chosen if a != b]},
                         schema={"first": pl.String, "second": pl.String})
    return discordant_counts(engine, frame, order)


def unordered_counts(engine: Engine, outcomes: pl.DataFrame, systems: Sequence[str] | None = None) -> pl.DataFrame:
    """Every unordered pair of distinct systems once: first, second, n_first_only, n_second_only.

    Each row's first system is the better one (more queries right where they differ; on a tie
    the earlier in `systems`, default sorted names); rows follow the pairs (i < j) of `systems`.
    """
    counts = pair_counts(engine, outcomes, systems)
    chosen = list(dict.fromkeys(counts["first"].to_list()))
    position = {s: i for i, s in enumerate(chosen)}
    ranked = counts.with_columns(pl.col("first").replace_strict(position, return_dtype=pl.Int64).alias("_i"),
                                 pl.col("second").replace_strict(position, return_dtype=pl.Int64).alias("_j"))
    kept = ranked.filter((pl.col("n_first_only") > pl.col("n_second_only"))
                         | ((pl.col("n_first_only") == pl.col("n_second_only")) & (pl.col("_i") < pl.col("_j"))))
    return (kept.with_columns(pl.min_horizontal("_i", "_j").alias("_a"), pl.max_horizontal("_i", "_j").alias("_b"))
            .sort("_a", "_b").select("first", "second", "n_first_only", "n_second_only"))


def comparison_family(engine: Engine, outcomes: pl.DataFrame, systems: Sequence[str] | None = None,
                      references: Sequence[str] = (), *, pairs: bool = True, p_name: str = "p_value") -> pl.DataFrame:
    """One Holm family: every unordered pair of `systems` once (first = the better; unless not
    `pairs`), then each of them against each of `references` (first = the system, second =
    the reference; a reference is not compared with itself). Columns first, second,
    n_first_only, n_second_only, z, <p_name>, p_holm, significant, z_significant."""
    refs = list(dict.fromkeys(references))
    if systems is None:
        systems = [s for s in _check_long_frame(outcomes)["system"].unique().sort().to_list() if s not in refs]
    parts = [unordered_counts(engine, outcomes, systems)] if pairs and len(systems) >= 2 else []
    parts += [reference_counts(engine, outcomes, ref, [s for s in systems if s != ref]).select(
        "first", "second", "n_first_only", "n_second_only") for ref in refs]
    if not parts:
        raise VprError(f"nothing to compare: {len(systems)} system(s) and no reference")
    return with_significance(pl.concat(parts), p_name=p_name)


def mcnemar_pairs(engine: Engine, outcomes: pl.DataFrame, systems: Sequence[str] | None = None, *,
                  both_orders: bool = False) -> pl.DataFrame:
    """Every unordered pair of distinct systems of a long frame (system, query_id, correct), once,
    first = the better (Z >= 0), compared on the queries both answered; one Holm family.

    Columns PAIR_COLUMNS. `both_orders` adds each pair's mirror image (first and second
    swapped, Z negated), rows then first-major in the order of `systems` (for heat maps).
    """
    if systems is not None and len(dict.fromkeys(systems)) < 2:
        raise VprError(f"McNemar needs at least two systems, got {len(systems)}: {', '.join(systems) or 'none'}")
    table = comparison_family(engine, outcomes, systems).select(PAIR_COLUMNS)
    if not both_orders:
        return table
    order = list(dict.fromkeys(systems)) if systems is not None else sorted(set(table["first"]) | set(table["second"]))
    position = {s: i for i, s in enumerate(order)}
    mirrored = table.select(pl.col("second").alias("first"), pl.col("first").alias("second"),
                            pl.col("n_second_only").alias("n_first_only"), pl.col("n_first_only").alias("n_second_only"),
                            -pl.col("z"), "p_value", "p_holm", "significant", "z_significant")
    return (pl.concat([table, mirrored.select(PAIR_COLUMNS)])
            .with_columns(pl.col("first").replace_strict(position, return_dtype=pl.Int64).alias("_i"),
                          pl.col("second").replace_strict(position, return_dtype=pl.Int64).alias("_j"))
            .sort("_i", "_j").drop("_i", "_j"))


def reference_counts(engine: Engine, outcomes: pl.DataFrame, reference: str,
                     systems: Sequence[str] | None = None) -> pl.DataFrame:
    """Each system (of `systems`, default every one but the reference) against `reference`:
    first = the system, second = the reference, n_first_only, n_second_only, n_queries
    (SQL significance/discordant_counts, on the queries both answered)."""
    frame, present = _checked(outcomes, None, minimum=1)
    if reference not in present:
        raise VprError(f"reference system {reference!r} not in the outcomes; it has: {', '.join(present)}")
    wanted = [s for s in (systems if systems is not None else present) if s != reference]
    unknown = [s for s in wanted if s not in present]
    if unknown:
        raise VprError(f"system(s) {unknown} not in the outcomes; it has: {', '.join(present)}")
    order = pl.DataFrame({"first": wanted, "second": [reference] * len(wanted)},
                         schema={"first": pl.String, "second": pl.String})
    return discordant_counts(engine, frame, order).select("first", "second", "n_first_only", "n_second_only",
                                                          "n_queries")


def technique_outcomes(engine: Engine, dataset: str, techniques: list[str] | None = None) -> pl.DataFrame:
    """The long frame (system, query_id, correct) of a dataset's techniques (SQL metrics/technique_outcomes)."""
    from .metrics import technique_outcomes as alone

    return alone(engine, dataset, techniques).select("system", "query_id", "correct")
