"""VPR_Tutorial's ground truth: GThard / GTsoft (R x Q) in an .npz (keys GThard, GTsoft) or a
MATLAB .mat (variables, or the fields of one struct such as `GT`), and the --gt-soft mask
(docs/methods.md §11). Read by readers.read_ground_truth and the ingest front ends."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..errors import VprError
from .arrays import boolean_matrix, named_arrays, pick_key
from .layout import gt_to_query_rows

HARD, SOFT = "GThard", "GTsoft"
SOFT_MODES = ("ignore", "mask")
GT_SUFFIXES = (".npz", ".mat")
SCORE_KEY = "S"


def find_name(arrays: Mapping[str, np.ndarray], name: str, source: Path | str) -> str | None:
    """`name` itself, else the one struct field of that name (e.g. GT.GThard), else None."""
    if name in arrays:
        return name
    fields = sorted(n for n in arrays if n.rsplit(".", 1)[-1] == name)
    if len(fields) > 1:
        raise VprError(f"{source}: several variables hold {name} ({', '.join(fields)}); choose one with --gt-key")
    return fields[0] if fields else None


def pick_gt_array(path: Path, suffix: str, key: str | None, *, max_ratio: float | None = None) -> tuple[np.ndarray, bool]:
    """The GT array of an .npz / .mat file, and whether the file is in VPR_Tutorial's format.

    `key` names the array (a struct field may be named without its struct, e.g. GTsoft);
    without it: GThard, else the single array, else `gt`. Only the chosen array is read.
    """
    arrays = named_arrays(path, suffix, max_ratio)
    hard = find_name(arrays, HARD, path)
    if key is not None:
        name = find_name(arrays, key, path)
        return (arrays[name] if name is not None else pick_key(arrays, key, path)), hard is not None
    if hard is not None:
        return arrays[hard], True
    return pick_key(arrays, None, path, prefer=("gt",)), False


def soft_only(path: Path, hard: np.ndarray, n_queries: int, n_refs: int, *, layout: str | None,
              scores_layout: str, max_ratio: float | None = None) -> np.ndarray:
    """The Q x R pairs in GTsoft but not in `hard` (the Q x R GThard matrix), read from `path`."""
    suffix = path.suffix.lower()
    if suffix not in GT_SUFFIXES:
        raise VprError(f"{path}: --gt-soft mask needs a VPR_Tutorial GT file (.npz or .mat holding {SOFT})")
    arrays = named_arrays(path, suffix, max_ratio)
    name = find_name(arrays, SOFT, path)
    if name is None:
        shown = ", ".join(sorted(arrays)) or "nothing"
        raise VprError(f"{path}: --gt-soft mask needs {SOFT}, but the file holds: {shown}")
    stated = layout if layout is not None else "rq"
    soft = gt_to_query_rows(boolean_matrix(np.asarray(arrays[name]), f"{path} ({name})"), stated,
                            n_queries, n_refs, f"{path} ({name})", scores_layout)
    return soft & ~hard


def mask_soft(similarity: np.ndarray, pairs: np.ndarray) -> tuple[np.ndarray, int]:
    """`similarity` (Q x R) with the `pairs` set to the minimum of the whole matrix; how many were set."""
    n = int(pairs.sum())
    if n == 0:
        return similarity, 0
    out = np.array(similarity, copy=True)
    out[pairs] = similarity.min()
    return out, n
