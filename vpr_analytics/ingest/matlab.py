"""MATLAB .mat files: every numeric or logical variable, struct fields included, by name.

v5/v7 files are read with scipy.io.loadmat (sparse matrices made dense); v7.3 files
(HDF5) with h5py when it is installed, else a clear error (v7.3 sparse matrices, cells and
strings are not read). A struct variable's fields appear as `STRUCT.FIELD` (e.g.
`GT.GThard`, the layout VPR_Tutorial's MATLAB code saves), nested structs as
`A.B.FIELD`. v7.3 datasets are transposed back to MATLAB's shape (HDF5 stores them
column-major, so h5py sees the dimensions reversed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import VprError

MAX_DEPTH = 4  # struct nesting followed; deeper fields are ignored


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else type(exc).__name__


def load_mat(path: Path | str) -> dict[str, np.ndarray]:
    """Every array of the .mat file at `path`, by (dotted) name; raises VprError when unreadable."""
    import scipy.io

    path = Path(path)
    try:
        data = scipy.io.loadmat(path)
    except NotImplementedError:  # scipy: "Please use HDF reader for matlab v7.3 files"
        return _load_v73(path)
    except Exception as exc:  # scipy decoding hostile bytes: MatReadError, zlib.error, ValueError, ...
        raise VprError(f"{path}: not a readable MATLAB .mat file ({type(exc).__name__}: {_first_line(exc)})") from None
    out: dict[str, np.ndarray] = {}
    for name, value in data.items():
        if not name.startswith("__"):
            _collect(out, name, value, 0)
    return out


def _collect(out: dict[str, np.ndarray], name: str, value: object, depth: int) -> None:
    if depth > MAX_DEPTH:
        return
    if hasattr(value, "toarray") and hasattr(value, "nnz"):  # a MATLAB sparse matrix (scipy.sparse)
        value = np.asarray(value.toarray())  # type: ignore[attr-defined]
    if not isinstance(value, np.ndarray):
        return
    if value.dtype.names:  # a struct: 1 x 1 record array whose fields are object cells
        if value.size != 1:
            return  # a struct array (several elements) has no single value per field
        record = value.reshape(-1)[0]
        for field in value.dtype.names:
            _collect(out, f"{name}.{field}", record[field], depth + 1)
        return
    out[name] = value


def _load_v73(path: Path) -> dict[str, np.ndarray]:
    try:
        import h5py  # type: ignore[import-not-found]
    except ImportError:
        raise VprError(f"{path}: is a MATLAB v7.3 (HDF5) file, which needs h5py (pip install h5py), "
                       "or save it with MATLAB's -v7 option") from None
    out: dict[str, np.ndarray] = {}
    try:
        with h5py.File(path, "r") as fh:
            _collect_h5(h5py, out, fh, "", 0)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise VprError(f"{path}: not a readable MATLAB v7.3 file ({_first_line(exc)})") from None
    return out


def _collect_h5(h5py, out: dict[str, np.ndarray], group, prefix: str, depth: int) -> None:  # type: ignore[no-untyped-def]
    for key, item in group.items():
        if key.startswith("#"):  # "#refs#", "#subsystem#": MATLAB's internal groups
            continue
        name = f"{prefix}{key}"
        if isinstance(item, h5py.Dataset):
            if item.dtype.kind in "biuf":  # cells and strings are references or chars, not matrices
                array = np.asarray(item[()])
                if item.attrs.get("MATLAB_class", b"") in (b"logical", "logical"):
                    array = array.astype(bool)
                out[name] = array.T
        elif isinstance(item, h5py.Group) and depth < MAX_DEPTH:
            _collect_h5(h5py, out, item, name + ".", depth + 1)
