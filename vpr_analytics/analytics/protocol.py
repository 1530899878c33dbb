"""Evaluation protocols made explicit: tolerance and radius sweeps (docs/methods.md §11).

A sweep recomputes R@1 and R@5 of every technique of a dataset for a list of tolerances
(|matched frame - query frame| <= n, for frame-aligned datasets) or radii (matched ref within
r metres of the query, for datasets with stored positions), from the stored top-5 lists of
`scores` (sql/metrics/protocol_sweep.sql), not from the ingested GT. So one ingest answers
"what would R@1 be under +-1 frames? under 10 m?".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import polars as pl

from ..engine import Engine
from ..errors import VprError

PROTOCOLS = ("tolerance", "radius")
DEFAULT_VALUES: dict[str, tuple[float, ...]] = {"tolerance": (0, 1, 2, 3, 4, 5, 10), "radius": (5, 10, 25, 50, 100)}
UNITS = {"tolerance": "frames", "radius": "m"}
SWEEP_INPUT = "sweep_values"  # the input of metrics/protocol_sweep: the values to sweep
LIST_LENGTH = 5  # the sweep reads each query's 5 best stored refs
SWEEP_COLUMNS = ["technique", "value", "n_queries", "r_at_1", "r_at_5"]


def parse_sweep(text: str) -> tuple[str, list[float]]:
    """`tolerance=0,1,2` -> ("tolerance", [0, 1, 2]); `radius` alone -> the default radii."""
    name, eq, rest = text.partition("=")
    protocol = name.strip().lower()
    if protocol not in PROTOCOLS:
        raise VprError(f"--sweep {text!r}: expected tolerance=N,N,... (frames) or radius=M,M,... (metres)")
    if not eq or not rest.strip():
        return protocol, [float(v) for v in DEFAULT_VALUES[protocol]]
    values: list[float] = []
    for part in rest.split(","):
        part = part.strip()
        if not part:
            continue
        try:
            v = float(part)
        except ValueError:
            raise VprError(f"--sweep {text!r}: {part!r} is not a number") from None
        if not math.isfinite(v) or v < 0:
            raise VprError(f"--sweep {text!r}: values must be finite and >= 0, got {part}")
        if protocol == "tolerance" and v != int(v):
            raise VprError(f"--sweep {text!r}: a tolerance counts frames, so it must be an integer, got {part}")
        if v not in values:
            values.append(v)
    if not values:
        raise VprError(f"--sweep {text!r}: no values")
    return protocol, sorted(values)


def dataset_protocol(engine: Engine, dataset: str) -> dict[str, Any]:
    """The dataset's row of `datasets` (n_queries, n_refs, GT kind and protocol columns)."""
    rows = engine.query(
        "SELECT dataset, n_queries, n_refs, gt_kind, gt_variant, gt_tolerance, gt_radius, frame_aligned "
        "FROM datasets WHERE dataset = $d", {"d": dataset}).to_dicts()
    if not rows:
        raise VprError(f"no dataset {dataset!r} in the lake")
    return rows[0]


def _n_positions(engine: Engine, dataset: str) -> dict[str, int]:
    frame = engine.query("SELECT side, count(*) AS n FROM positions WHERE dataset = $d GROUP BY side",
                         {"d": dataset})
    return dict(zip(frame["side"].to_list(), frame["n"].to_list(), strict=True))


def sweep_support(engine: Engine, dataset: str) -> dict[str, str | None]:
    """For each protocol, None when the dataset supports its sweep, else why not."""
    row = dataset_protocol(engine, dataset)
    why: dict[str, str | None] = {}
    if row["frame_aligned"]:
        why["tolerance"] = None
    elif row["gt_variant"] is None:  # every ingest since the protocol columns exist writes gt_variant
        why["tolerance"] = (f"dataset {dataset} was ingested before datasets recorded their GT protocol; ingest it "
                            "again (frame-aligned sequences: with --gt-tolerance N or --frame-aligned)")
    else:
        why["tolerance"] = (f"dataset {dataset} is not recorded as frame-aligned (its GT is not 'same index +- n'); "
                            "ingest it with --gt-tolerance N, or --frame-aligned if query i and ref i show the same "
                            "place")
    counts = _n_positions(engine, dataset)
    if counts.get("query") == row["n_queries"] and counts.get("ref") == row["n_refs"]:
        why["radius"] = None
    else:
        why["radius"] = (f"dataset {dataset} has no stored positions; ingest it with --query-positions and "
                         "--ref-positions (or with `vpr ingest vme`)")
    return why


def check_lists(engine: Engine, dataset: str) -> None:
    """Refuse techniques whose top-K storage keeps fewer than the 5 refs a sweep reads."""
    short = engine.query("SELECT technique, top_k FROM techniques WHERE dataset = $d AND top_k < $n "
                         "ORDER BY technique", {"d": dataset, "n": LIST_LENGTH})
    if short.height:
        names = ", ".join(f"{t} (--top-k {k})" for t, k in short.rows())
        raise VprError(f"dataset {dataset}: the sweep needs each query's {LIST_LENGTH} best refs, but {names} "
                       f"kept fewer; ingest again with --top-k {LIST_LENGTH} or more (or the full matrix)")


def protocol_sweep(engine: Engine, dataset: str, protocol: str, values: Sequence[float]) -> pl.DataFrame:
    """R@1 and R@5 per technique and value: columns technique, value, n_queries, r_at_1, r_at_5.

    Raises VprError when the dataset does not support the protocol (not frame-aligned, no
    positions) or a technique's top-K storage keeps fewer than 5 refs per query.
    """
    if protocol not in PROTOCOLS:
        raise VprError(f"unknown sweep protocol {protocol!r}; choose one of {', '.join(PROTOCOLS)}")
    if not values:
        raise VprError("a sweep needs at least one value")
    reason = sweep_support(engine, dataset)[protocol]
    if reason:
        raise VprError(f"cannot sweep {protocol}: {reason}")
    check_lists(engine, dataset)
    values_frame = pl.DataFrame({"value": [float(v) for v in values]}, schema={"value": pl.Float64})
    frame = engine.sql("metrics/protocol_sweep", inputs={SWEEP_INPUT: values_frame}, dataset=dataset, protocol=protocol)
    if frame.is_empty():
        raise VprError(f"no stored scores for dataset {dataset!r} (ingest it first)")
    return frame.select(SWEEP_COLUMNS).sort("technique", "value")
