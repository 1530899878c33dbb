"""Readers for the files users bring: similarity matrices, ground truth, descriptors.

Every reader returns plain numpy arrays (or a `GroundTruth`) and raises `VprError` with
the file's path and the problem; none touches the lake.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa

from ..errors import VprError
from ..settings.ingest import ScoresSettings
from .arrays import boolean_matrix, named_arrays, pick_key
from .csv_tables import check_ids, first_duplicate, gt_pairs_csv, pivot_long, score_matrix_csv
from .ground_truth import GroundTruth
from .layout import LAYOUTS, gt_to_query_rows
from .safe_pickle import load_npy
from .tutorial_gt import pick_gt_array

MATRIX_SUFFIXES = (".npy", ".npz", ".csv", ".parquet", ".mat")
ARRAY_SUFFIXES = (".npy", ".npz", ".mat")  # files of named arrays, read by `_array`
DESCRIPTOR_SUFFIXES = ARRAY_SUFFIXES
GT_LAYOUTS = LAYOUTS  # stated, never guessed (docs/methods.md §11); `auto` is refused


def _existing(path: Path | str, kinds: tuple[str, ...], what: str) -> tuple[Path, str]:
    path = Path(path)
    if not path.exists():
        raise VprError(f"{path}: no such file")
    if path.is_dir():
        raise VprError(f"{path}: is a folder, expected a {what} file")
    suffix = path.suffix.lower()
    if suffix not in kinds:
        raise VprError(f"{path}: cannot read {what} from a {suffix or 'suffix-less'} file; use {', '.join(kinds)}")
    return path, suffix


def _numeric_2d(a: np.ndarray, source: Path | str, what: str) -> np.ndarray:
    a = np.asarray(a)
    if a.dtype.hasobject:
        try:
            a = a.astype(np.float64)
        except (TypeError, ValueError, OverflowError, RecursionError):
            raise VprError(f"{source}: the {what} holds non-numeric objects") from None
    if a.ndim != 2:
        raise VprError(f"{source}: the {what} must be a 2-D array, got shape {a.shape}")
    if a.size == 0:
        raise VprError(f"{source}: the {what} is empty (shape {a.shape})")
    if a.dtype.kind not in "iuf":  # bool, complex, timedelta, strings, records are not scores
        raise VprError(f"{source}: the {what} must hold real numbers, got dtype {a.dtype}")
    return a


# --- similarity matrices ------------------------------------------------------------------

def read_matrix(path: Path | str, key: str | None = None, *, max_ratio: float | None = None) -> np.ndarray:
    """A score matrix, as stored, from .npy, .npz or MATLAB .mat (`key` or the single array), .csv or .parquet.

    `max_ratio`: a compressed .npz member or .mat variable may inflate to at most this
    many times its size (ingest/npz.py, ingest/matlab.py).
    """
    path, suffix = _existing(path, MATRIX_SUFFIXES, "score matrix")
    if suffix in ARRAY_SUFFIXES:
        a = _array(path, suffix, key, max_ratio)
    elif suffix == ".csv":
        a = score_matrix_csv(path)
    else:
        a = _parquet_matrix(path)
    return _numeric_2d(a, path, "score matrix")


def finite_or_error(a: np.ndarray, source: Path | str, what: str) -> None:
    bad = ~np.isfinite(a)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise VprError(f"{source}: {int(bad.sum())} NaN or infinite value(s) in the {what}, first at {idx}")


def to_similarity(matrix: np.ndarray, *, distance: bool) -> tuple[np.ndarray, str]:
    """The matrix as similarities (distances negated) and the conversion's description."""
    if distance:
        return -np.asarray(matrix, dtype=np.float64), "distance negated"
    return matrix, ""


def _parquet_matrix(path: Path) -> np.ndarray:
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        raise VprError(f"{path}: not a readable Parquet file ({_first_line(exc)})") from None
    names = table.column_names
    if len(set(names)) != len(names):
        raise VprError(f"{path}: column names repeat: {sorted({n for n in names if names.count(n) > 1})}")
    if {"query_id", "ref_id", "similarity"} <= set(names):
        return _long_to_matrix(table, path)
    for name, typ in zip(names, table.schema.types, strict=True):
        if not (pa.types.is_integer(typ) or pa.types.is_floating(typ)):
            raise VprError(f"{path}: column {name!r} is {typ}, not numeric (expected one numeric column per "
                           "reference, or long format query_id, ref_id, similarity)")
    if table.num_rows == 0 or not names:
        raise VprError(f"{path}: the score matrix is empty ({table.num_rows} rows, {len(names)} columns)")
    cols = [table.column(n).to_numpy(zero_copy_only=False).astype(np.float64) for n in names]
    return np.stack(cols, axis=1)


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else type(exc).__name__


def _long_to_matrix(table: pa.Table, path: Path) -> np.ndarray:
    """Pivot (query_id, ref_id, similarity) rows into a full Q x R matrix; every pair exactly once."""
    for name, ok in (("query_id", pa.types.is_integer), ("ref_id", pa.types.is_integer),
                     ("similarity", lambda t: pa.types.is_integer(t) or pa.types.is_floating(t))):
        typ = table.schema.field(name).type
        if not ok(typ) or table.column(name).null_count:
            raise VprError(f"{path}: column {name} is {typ}" + (" with nulls" if ok(typ) else "")
                           + ", expected integer ids and numeric similarities")
    return pivot_long(table.column("query_id").to_numpy(), table.column("ref_id").to_numpy(),
                      table.column("similarity").to_numpy(), str(path), lambda i: f"row {i + 1}")


# --- ground truth -------------------------------------------------------------------------

def vprbench_ground_truth(array: np.ndarray, n_refs: int, source: str) -> GroundTruth:
    """GT from VPR-Bench's Q x 2 object array of [query_id, [acceptable ref ids]]."""
    a = np.asarray(array, dtype=object)
    if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] == 0:
        raise VprError(f"{source}: a VPR-Bench ground truth is a Q x 2 array [query_id, [ref ids]], got shape {a.shape}")
    try:
        rows = [[_integer(x) for x in np.asarray(refs if refs is not None else [], dtype=object).reshape(-1)]
                for refs in a[:, 1]]
        qids = [_integer(q) for q in a[:, 0]]
    except (TypeError, ValueError, OverflowError, RecursionError):
        raise VprError(f"{source}: rows must be [integer query_id, [integer ref ids]]") from None
    q = np.repeat(np.asarray(qids, np.int64), [len(r) for r in rows])
    r = np.asarray([x for row in rows for x in row], np.int64)
    return GroundTruth.from_pairs(q, r, a.shape[0], n_refs, kind="vprbench_npy", source=source)


def _integer(x: object) -> int:
    v = float(x)  # type: ignore[arg-type]
    if not np.isfinite(v) or v != int(v) or abs(v) >= 2**62:  # beyond any matrix, and int64 range
        raise ValueError(x)
    return int(v)


def read_ground_truth(path: Path | str, n_queries: int, n_refs: int, *, layout: str | None = None,
                      key: str | None = None, notes: list[str] | None = None,
                      scores_layout: str = ScoresSettings.layout, max_ratio: float | None = None) -> GroundTruth:
    """GT for a Q x R matrix from a VPR-Bench .npy, a boolean matrix (.npy/.npz/.mat) or a pairs CSV.

    `layout` states how a boolean matrix is laid out: `qr` (queries x refs) or `rq` (refs x
    queries). None: `rq` for a VPR_Tutorial file (GThard / GTsoft, R x Q by that format),
    else `scores_layout`, the layout the score matrix was stated in. A matrix that fits
    only transposed is refused (docs/methods.md §11).
    """
    path, suffix = _existing(path, (".npy", ".npz", ".csv", ".mat"), "ground truth")
    if suffix == ".csv":
        return _pairs_csv(path, n_queries, n_refs)
    tutorial = False
    if suffix == ".npy":
        a = load_npy(path)
    else:
        a, tutorial = pick_gt_array(path, suffix, key, max_ratio=max_ratio)
    if a.dtype.hasobject:
        return vprbench_ground_truth(a, n_refs, str(path))
    stated = layout if layout is not None else ("rq" if tutorial else scores_layout)
    return _boolean_gt(a, path, n_queries, n_refs, stated, notes if notes is not None else [], scores_layout)


def _boolean_gt(a: np.ndarray, path: Path, n_queries: int, n_refs: int, layout: str, notes: list[str],
                scores_layout: str | None = None) -> GroundTruth:
    a = gt_to_query_rows(boolean_matrix(a, path), layout, n_queries, n_refs, path, scores_layout)
    return GroundTruth.from_matrix(a, kind="boolean_matrix", source=str(path))


def _pairs_csv(path: Path, n_queries: int, n_refs: int) -> GroundTruth:
    q_raw, r_raw, where = gt_pairs_csv(path)
    q = check_ids(q_raw, "query_id", str(path), where)
    r = check_ids(r_raw, "ref_id", str(path), where)
    for name, ids, n in (("query", q, n_queries), ("ref", r, n_refs)):
        if ids.size and ids.max() >= n:
            i = int(np.argmax(ids >= n))
            raise VprError(f"{path}: {where(i)}: {name} id {ids[i]} is out of range 0..{n - 1} (the scores are "
                           f"{n_queries} x {n_refs})")
    dup = first_duplicate(q, r, n_refs)
    if dup is not None:
        raise VprError(f"{path}: {where(dup[0])}: duplicate pair (query_id {q[dup[0]]}, ref_id {r[dup[0]]}), "
                       f"first given on {where(dup[1])}")
    return GroundTruth.from_pairs(q, r, n_queries, n_refs, kind="pairs_csv", source=str(path))


# --- descriptors --------------------------------------------------------------------------

def read_descriptors(path: Path | str, key: str | None = None, *, max_ratio: float | None = None) -> np.ndarray:
    """An N x D descriptor matrix (one row per image) from .npy, .npz or MATLAB .mat."""
    path, suffix = _existing(path, DESCRIPTOR_SUFFIXES, "descriptor")
    a = _numeric_2d(_array(path, suffix, key, max_ratio), path, "descriptor matrix")
    finite_or_error(a, path, "descriptors")
    return a


def _array(path: Path, suffix: str, key: str | None, max_ratio: float | None) -> np.ndarray:
    """The array of a .npy, or the one `key` names (else the single one) of an .npz / .mat."""
    if suffix == ".npy":
        return load_npy(path)
    return pick_key(named_arrays(path, suffix, max_ratio), key, path)
