"""Sequence matching (docs/methods.md §13): a technique's score matrix, averaged along diagonals.

`seq_matrix` computes seq_S of one technique in SQL (sql/sequence/normalised.sql, then
sql/sequence/seq_scores.sql, as one pipeline per block of queries): the velocities and offsets
are a small table (`offsets_frame`), the stored rows are joined with it and grouped by (q, r),
and DuckDB aggregates; Python only receives each block's Q_block x R result and places it in
a float32 matrix. Memory stays bounded: a block of queries asks DuckDB for about
`block_cells` x (L x |V|) joined rows, whatever the dataset's size.

`check_sequence_source` refuses what the formula cannot mean: a dataset whose queries and
references are not known to be in traversal order (GT neither frame-aligned nor built from
positions), and a technique stored top-K (K < R).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import polars as pl

from ..engine import Engine
from ..errors import VprError

BLOCK_CELLS = 1 << 20
"""Output cells per SQL query (1M: with L = 11 and 3 velocities, ~35M joined rows per query)."""

SUFFIX = "_seq"


def sequence_name(technique: str, length: int) -> str:
    """The id of the sequence technique of `technique` with window `length`: `<technique>_seq<L>`."""
    return f"{technique}{SUFFIX}{length}"


def offset(velocity: float, k: int) -> int:
    """o = floor(v k + 0.5): the reference offset of term k at velocity v (docs/methods.md §13)."""
    return math.floor(velocity * k + 0.5)


def offsets_frame(length: int, velocities: Sequence[float]) -> pl.DataFrame:
    """The small table of the SQL join: one row (velocity, velocity_index, k, dr) per velocity and k in [-h, h]."""
    h = (length - 1) // 2
    rows = [(float(v), i, k, offset(v, k)) for i, v in enumerate(velocities) for k in range(-h, h + 1)]
    return pl.DataFrame(rows, schema={"velocity": pl.Float64, "velocity_index": pl.Int32, "k": pl.Int32,
                                      "dr": pl.Int32}, orient="row")


@dataclass(frozen=True)
class SequenceSource:
    """A dataset and technique sequence matching may read: its size, how it is stored, and the
    largest |similarity| of its matrix (score_stats), which sets the integer sums' resolution."""

    dataset: str
    technique: str
    n_queries: int
    n_refs: int
    soft_masked: bool | None
    magnitude: float = 1.0
    top_k: int | None = None


TERM_BITS = 40
"""Each summed term is a whole multiple of 2^-TERM_BITS times the bound of its magnitude: at most
2^TERM_BITS units each, so a sum of up to 2^20 terms stays below 2^60 (int64, any engine)."""


def quantum(bound: float, bits: int = TERM_BITS) -> float:
    """The power of two 2^(e - bits), 2^e the least power of two >= `bound`: the resolution of the
    integer sums of terms whose magnitude is at most `bound`."""
    if not bound > 0 or not math.isfinite(bound):
        return math.ldexp(1.0, -bits)
    return math.ldexp(1.0, math.frexp(bound)[1] - bits)


def quanta(source: SequenceSource, normalise: str) -> dict[str, float]:
    """The resolutions of the sums: of the similarities (the mean), of their squared deviations
    (the variance) and of the normalised terms (the window means). A population z-score is at
    most sqrt(R - 1) in magnitude, a min-max value at most 1."""
    b = source.magnitude
    bound_n = {"minmax": 1.0, "zscore": math.sqrt(max(source.n_refs, 1)), "none": b}[normalise]
    return {"quantum": quantum(b), "quantum_sq": quantum(4 * b * b), "quantum_n": quantum(bound_n)}


def check_sequence_dataset(engine: Engine, dataset: str) -> None:
    """A VprError when the dataset's GT does not say its frames are in traversal order."""
    rows = engine.query("SELECT frame_aligned, gt_radius FROM datasets "
                        "WHERE dataset = $d", {"d": dataset}).to_dicts()
    if not rows:
        raise VprError(f"dataset {dataset} is not in the lake (see `vpr datasets`)")
    row = rows[0]
    if not (row["frame_aligned"] or row["gt_radius"] is not None):
        raise VprError(f"dataset {dataset}: sequence matching needs queries and references in traversal order, "
                       "and its GT is neither frame-aligned nor built from positions (ingest it with "
                       "--gt-tolerance N, --frame-aligned, or query and ref positions)")


def check_sequence_source(engine: Engine, dataset: str, technique: str) -> SequenceSource:
    """The technique as sequence matching reads it; refused when the dataset's frames are not in
    traversal order, or the lake lacks the technique or stores it top-K."""
    check_sequence_dataset(engine, dataset)
    source = sequence_source(engine, dataset, technique)
    if source.top_k is not None and source.top_k < source.n_refs:
        raise VprError(f"technique {technique} of dataset {dataset} is stored top-K (K = {source.top_k} of "
                       f"{source.n_refs} references): sequence matching needs the full matrix; ingest it "
                       "without --top-k")
    return source


def sequence_source(engine: Engine, dataset: str, technique: str) -> SequenceSource:
    """The size, storage and magnitude of a stored technique (no check of the dataset's order)."""
    size = engine.query("SELECT n_queries, n_refs FROM datasets WHERE dataset = $d", {"d": dataset})
    rows = engine.query("SELECT top_k, soft_masked FROM techniques WHERE dataset = $d AND technique = $t",
                        {"d": dataset, "t": technique}).to_dicts()
    if size.height != 1 or not rows:
        raise VprError(f"technique {technique} is not in dataset {dataset} (see `vpr datasets`)")
    stats = engine.query("SELECT max(greatest(abs(min_similarity), abs(max_similarity))) AS b FROM score_stats "
                         "WHERE dataset = $d AND technique = $t", {"d": dataset, "t": technique})
    magnitude = stats["b"][0] if stats.height else None
    return SequenceSource(dataset, technique, int(size["n_queries"][0]), int(size["n_refs"][0]),
                          rows[0]["soft_masked"], float(magnitude) if magnitude is not None else 1.0,
                          rows[0]["top_k"])


def query_blocks(n_queries: int, n_refs: int, block_cells: int = BLOCK_CELLS) -> list[tuple[int, int]]:
    """[q_lo, q_hi) ranges covering the queries, about `block_cells` output cells each."""
    step = max(1, block_cells // max(n_refs, 1))
    return [(lo, min(lo + step, n_queries)) for lo in range(0, n_queries, step)]


def seq_block(engine: Engine, source: SequenceSource, offsets: pl.DataFrame, length: int, normalise: str,
              q_lo: int, q_hi: int) -> pl.DataFrame:
    """seq_S for the queries [q_lo, q_hi): rows (query_id, ref_id, similarity), one per cell."""
    h = (length - 1) // 2
    q = quanta(source, normalise)
    with engine.pipeline("seqmatch") as p:
        p.frame("seq_offsets", offsets)
        p.step("seq_normalised", "sequence/normalised", dataset=source.dataset, technique=source.technique,
               normalise=normalise, q_lo=max(0, q_lo - h), q_hi=min(source.n_queries, q_hi + h),
               quantum=q["quantum"], quantum_sq=q["quantum_sq"])
        p.step("seq_scores", "sequence/seq_scores", q_lo=q_lo, q_hi=q_hi, n_refs=source.n_refs,
               quantum=q["quantum_n"], n_velocities=offsets["velocity_index"].n_unique())
        return p.fetch_one("seq_scores")


def seq_matrix(engine: Engine, source: SequenceSource, length: int, velocities: Sequence[float],
               normalise: str, *, block_cells: int = BLOCK_CELLS) -> np.ndarray:
    """seq_S of docs/methods.md §13 as a Q x R float32 matrix, computed in SQL block by block."""
    if length < 1 or length % 2 == 0:
        raise VprError(f"--length: {length} is not an odd number >= 1")
    offsets = offsets_frame(length, velocities)
    out = np.empty((source.n_queries, source.n_refs), dtype=np.float32)
    for q_lo, q_hi in query_blocks(source.n_queries, source.n_refs, block_cells):
        block = seq_block(engine, source, offsets, length, normalise, q_lo, q_hi)
        expected = (q_hi - q_lo) * source.n_refs
        if block.height != expected:
            raise VprError(f"technique {source.technique} of dataset {source.dataset}: scores hold "
                           f"{block.height} of the {expected} cells of queries {q_lo}..{q_hi - 1}; "
                           "sequence matching needs the full matrix (`vpr lake check`)")
        q = block["query_id"].to_numpy()
        r = block["ref_id"].to_numpy()
        out[q, r] = block["similarity"].to_numpy().astype(np.float32)
    return out
