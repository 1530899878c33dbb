"""Files of named arrays (.npz archives, MATLAB .mat files): reading one array by name, and
turning a GT array into a boolean matrix. The primitives under readers.py and tutorial_gt.py."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import VprError
from .matlab import load_mat
from .safe_pickle import load_npz


def named_arrays(path: Path, suffix: str, max_ratio: float | None = None) -> Mapping[str, np.ndarray]:
    """The arrays of an .npz or .mat file by name, each read (within the bounds) when looked up."""
    if suffix == ".npz":
        return load_npz(path, max_ratio=max_ratio)
    return load_mat(path, max_ratio=max_ratio)


def pick_key(arrays: Mapping[str, Any], key: str | None, source: Path | str, *, prefer: tuple[str, ...] = ()) -> np.ndarray:
    """The array named `key`, else the only array, else the first of `prefer` present.

    Only the chosen array is read when `arrays` reads lazily (a .npz archive).
    """
    names = sorted(arrays)
    shown = [n if n.isprintable() else repr(n) for n in names]  # member names are file content: one line
    if key is not None:
        if key not in arrays:
            raise VprError(f"{source}: no array named {key!r}; it holds: {', '.join(shown) or 'nothing'}")
        return arrays[key]
    if len(names) == 1:
        return arrays[names[0]]
    for name in prefer:
        if name in arrays:
            return arrays[name]
    if not names:
        raise VprError(f"{source}: holds no arrays")
    raise VprError(f"{source}: holds several arrays ({', '.join(shown)}); choose one with --key")


def boolean_matrix(a: np.ndarray, path: Path | str) -> np.ndarray:
    """`a` as a 2-D boolean GT matrix (0/1 or True/False values), else a VprError."""
    if a.ndim != 2:
        raise VprError(f"{path}: a ground-truth matrix must be 2-D, got shape {a.shape}")
    if a.dtype != np.bool_:
        if a.dtype.hasobject or not np.issubdtype(a.dtype, np.number):
            raise VprError(f"{path}: neither a boolean GT matrix nor a VPR-Bench [query_id, [ref ids]] array "
                           f"(dtype {a.dtype}, shape {a.shape})")
        if not np.isin(a, (0, 1)).all():
            raise VprError(f"{path}: a ground-truth matrix must hold only 0/1 or True/False values")
        a = a.astype(bool)
    return a
