"""MATLAB .mat descriptor files, read with bounded memory.

scipy's loadmat allocates what a variable's header declares (a 100-byte file declaring a
30000 x 30000 cell array costs 7 GB) and inflates compressed variables to their declared
size. So before loadmat runs: every compressed variable of a v5 file is inflated once,
as a stream, and refused beyond `--max-ratio` times its compressed size; the variables
are listed from their headers only (`whosmat`); and only the chosen one, if it is a
numeric or logical array whose element count the inflated bytes can hold, is loaded.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import VprError
from ..limits import MAX_RATIO, shown_bytes

MI_MATRIX, MI_COMPRESSED = 14, 15
NUMERIC_CLASSES = {"double", "single", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64",
                   "logical"}
Picker = Callable[..., Any]  # readers.pick_key: (name -> value, --key, file) -> the chosen value


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else type(exc).__name__


def inflated_size(path: Path, max_ratio: float) -> int | None:
    """Bytes a v5 file's variables take once inflated (None for other versions: scipy judges them).

    Each compressed variable is inflated in 1 MiB steps and refused as soon as it passes
    `max_ratio` times its compressed size.
    """
    with open(path, "rb") as fh:
        size = fh.seek(0, 2)
        fh.seek(0)
        head = fh.read(128)
        if len(head) < 128 or head[126:128] not in (b"IM", b"MI"):
            return None
        order = "<" if head[126:128] == b"IM" else ">"
        if struct.unpack(order + "H", head[124:126])[0] != 0x0100:  # 0x0200: v7.3, an HDF5 file
            return None
        total, pos, index = 0, 128, 0
        while pos + 8 <= size:
            fh.seek(pos)
            dtype, nbytes = struct.unpack(order + "II", fh.read(8))
            if dtype >> 16:  # small data element: 4 bytes of data in the tag itself
                pos += 8
                continue
            if dtype == MI_COMPRESSED:
                total += _inflate(fh, nbytes, max_ratio, f"{path}: variable {index + 1}")
                pos += 8 + nbytes
            else:
                total += nbytes
                pos += 8 + nbytes + (-nbytes % 8)
            index += 1
        return total


def _inflate(fh: Any, nbytes: int, max_ratio: float, what: str) -> int:
    limit = int(max_ratio * max(nbytes, 1))
    inflater = zlib.decompressobj()
    produced, left = 0, nbytes
    while left > 0 and not inflater.eof:
        chunk = fh.read(min(left, 1 << 20))
        if not chunk:
            break
        left -= len(chunk)
        data = inflater.decompress(chunk, 1 << 20)
        while True:
            produced += len(data)
            if produced > limit:
                raise VprError(f"{what} inflates to more than {shown_bytes(limit)} from {nbytes} compressed bytes, "
                               f"above --max-ratio {max_ratio:g} (a decompression bomb?)")
            if not inflater.unconsumed_tail or inflater.eof:
                break
            data = inflater.decompress(inflater.unconsumed_tail, 1 << 20)
    return produced


def read_mat(path: Path, key: str | None, pick: Picker, max_ratio: float | None = None) -> np.ndarray:
    """The chosen numeric variable of a .mat file (v7.3 through h5py)."""
    import scipy.io

    ratio = MAX_RATIO if max_ratio is None else max_ratio
    try:
        inflated = inflated_size(path, ratio)
        variables = scipy.io.whosmat(path)
    except NotImplementedError:  # scipy: "Please use HDF reader for matlab v7.3 files"
        return read_mat_v73(path, key, pick)
    except VprError:
        raise
    except Exception as exc:  # scipy / zlib / struct decoding hostile bytes
        raise VprError(f"{path}: not a readable MATLAB .mat file ({type(exc).__name__}: {_first_line(exc)})") from None
    shown = {name: name for name, _, cls in variables if cls != "sparse"}
    name = pick(shown, key, path)
    shape, cls = next((s, c) for n, s, c in variables if n == name)
    if cls not in NUMERIC_CLASSES:
        raise VprError(f"{path}: variable {name} is a {cls} array, not a numeric matrix")
    elements = int(np.prod(shape, dtype=object))
    room = inflated if inflated is not None else path.stat().st_size
    if elements > room:  # every element takes at least one byte of (inflated) data
        raise VprError(f"{path}: variable {name} declares {' x '.join(map(str, shape))} = {elements} elements but "
                       f"the file holds {room} bytes of data (corrupt or hostile)")
    try:
        return np.asarray(scipy.io.loadmat(path, variable_names=[name])[name])
    except Exception as exc:
        raise VprError(f"{path}: not a readable MATLAB .mat file ({type(exc).__name__}: {_first_line(exc)})") from None


def read_mat_v73(path: Path, key: str | None, pick: Picker) -> np.ndarray:
    try:
        import h5py  # type: ignore[import-not-found]
    except ImportError:
        raise VprError(f"{path}: is a MATLAB v7.3 (HDF5) file, which needs h5py (pip install h5py), "
                       "or save it with MATLAB's -v7 option") from None
    try:
        with h5py.File(path, "r") as fh:
            datasets = {k: k for k, v in fh.items() if isinstance(v, h5py.Dataset)}
            return np.asarray(fh[pick(datasets, key, path)][()]).T  # MATLAB is column-major: h5py sees it reversed
    except OSError as exc:
        raise VprError(f"{path}: not a readable MATLAB v7.3 file ({exc})") from None
