"""Reading .npy / .npz files without letting a pickle run code.

VPR-Bench ships object arrays pickled by Python 2 (`encoding='latin1'`). `np.load(...,
allow_pickle=True)` would execute whatever callable such a pickle names, so object arrays
are read here with an unpickler that admits only numpy array, dtype and scalar
reconstruction and plain builtin containers; any other global is refused with a
`VprError` naming the file and the global. Arrays without Python objects are read by
numpy with `allow_pickle=False`.

Nothing a file names is allocated before it is checked: a header whose shape needs more
bytes than the file holds is refused, and a pickle cannot call `numpy.ndarray(shape)`,
`bytes(n)` or `bytearray(n)`. Whatever the header parser or the unpickler raise on
hostile bytes becomes a one-line `VprError`.
"""

from __future__ import annotations

import _compat_pickle
import builtins
import io
import math
import pickle
import zipfile
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.lib import format as npformat

from ..errors import VprError

try:  # numpy >= 2
    from numpy._core import multiarray as _multiarray
    from numpy._core import numeric as _numeric
except ImportError:  # pragma: no cover - numpy 1.x
    from numpy.core import multiarray as _multiarray  # type: ignore[no-redef]
    from numpy.core import numeric as _numeric  # type: ignore[no-redef]


def _codecs_encode(text: object, encoding: str = "utf-8") -> bytes:
    """`_codecs.encode` as Python 3 pickles bytes at protocol <= 2, limited to latin-1 text."""
    if not isinstance(text, str) or encoding.replace("_", "-").lower() not in ("latin1", "latin-1"):
        raise pickle.UnpicklingError(f"_codecs.encode({type(text).__name__}, {encoding!r}) is not plain data")
    return text.encode("latin1")


class _NdarrayClass:
    """Stands for `numpy.ndarray` in a pickle: numpy's pickles only pass it to `_reconstruct`.

    Calling the real class from a pickle (`ndarray(shape)`) would allocate an uninitialised
    array of any size the pickle names; this stand-in cannot be called.
    """


_NDARRAY = _NdarrayClass()


def _reconstruct(subtype: object, shape: object, dtype: object) -> np.ndarray:
    """numpy's `_reconstruct(ndarray, (0,), b'b')`; BUILD then sets the real data, checked by numpy."""
    if subtype is not _NDARRAY or not isinstance(shape, tuple) or len(shape) > 32 \
            or not all(isinstance(n, int) and 0 <= n <= 1 for n in shape):
        raise pickle.UnpicklingError("numpy _reconstruct called with other arguments than numpy's pickles use")
    return _multiarray._reconstruct(np.ndarray, shape, dtype)  # type: ignore[return-value]


def _sized(kind: type) -> Any:
    """`bytes` / `bytearray` from data only: `bytearray(2**40)` would allocate the size a pickle names."""
    def make(*args: Any) -> Any:
        if args and isinstance(args[0], int):
            raise pickle.UnpicklingError(f"{kind.__name__}(int) is not plain data")
        return kind(*args)
    return make


_ARRAY_GLOBALS: dict[str, Any] = {
    "_reconstruct": _reconstruct,
    "scalar": _multiarray.scalar,
}
_BUILTINS = ("list", "dict", "tuple", "set", "frozenset", "str", "int", "float", "complex", "bool")

# (module, name) -> the object the pickle may use; nothing is imported by name
ALLOWED: dict[tuple[str, str], Any] = {
    ("numpy", "ndarray"): _NDARRAY,
    ("numpy", "dtype"): np.dtype,
    ("numpy.core.numeric", "_frombuffer"): _numeric._frombuffer,  # type: ignore[attr-defined]
    ("numpy._core.numeric", "_frombuffer"): _numeric._frombuffer,  # type: ignore[attr-defined]
    ("_codecs", "encode"): _codecs_encode,
    **{(mod, name): obj for name, obj in _ARRAY_GLOBALS.items()
       for mod in ("numpy.core.multiarray", "numpy._core.multiarray")},
    **{("builtins", name): getattr(builtins, name) for name in _BUILTINS},
    ("builtins", "bytes"): _sized(bytes),
    ("builtins", "bytearray"): _sized(bytearray),
}


class RestrictedUnpickler(pickle.Unpickler):
    """An unpickler whose `find_class` admits only the globals in `ALLOWED`."""

    def __init__(self, file: IO[bytes], *, source: str):
        super().__init__(file, encoding="latin1", fix_imports=True)
        self.source = source

    def find_class(self, module: str, name: str) -> Any:
        # Python 2 names (`__builtin__`, `copy_reg`) as the standard unpickler maps them
        if (module, name) in _compat_pickle.NAME_MAPPING:
            module, name = _compat_pickle.NAME_MAPPING[(module, name)]
        module = _compat_pickle.IMPORT_MAPPING.get(module, module)
        obj = ALLOWED.get((module, name))
        if obj is None:
            raise VprError(f"{self.source}: refuses to load {_shown(module + '.' + name)}: pickles can run code, and this one "
                           "holds more than numpy arrays and plain containers")
        return obj

    def persistent_load(self, pid: Any) -> Any:
        raise VprError(f"{self.source}: refuses to load a persistent id: pickles can run code")


def _shown(text: str) -> str:
    """`text` as is when printable, else its repr (a message stays one line)."""
    return text if text.isprintable() else repr(text)


def _problem(exc: BaseException) -> str:
    """The first line of an exception's message (decoders' messages may span lines)."""
    lines = str(exc).strip().splitlines()
    return _shown(lines[0]) if lines else type(exc).__name__


def _read(fh: IO[bytes], source: str) -> np.ndarray:
    # numpy's header parser and the unpickler decode untrusted bytes, so any exception they
    # raise (ValueError, TokenError, RecursionError, OverflowError, ...) means a corrupt file
    try:
        version = npformat.read_magic(fh)
        if version == (1, 0):
            shape, fortran, dtype = npformat.read_array_header_1_0(fh)
        elif version in ((2, 0), (3, 0)):  # 3.0 differs only by a UTF-8 header (field names are ASCII)
            shape, fortran, dtype = npformat.read_array_header_2_0(fh)
        else:
            raise ValueError(f"unsupported .npy format version {version[0]}.{version[1]}")
    except Exception as exc:
        raise VprError(f"{source}: not a readable .npy file ({_problem(exc)})") from None
    if not dtype.hasobject:
        _check_data_size(fh, shape, dtype, source)
        fh.seek(0)
        try:
            return np.asarray(npformat.read_array(fh, allow_pickle=False))
        except MemoryError:
            raise VprError(f"{source}: the array ({shape} of {dtype}) does not fit in memory") from None
        except Exception as exc:
            raise VprError(f"{source}: corrupt .npy data ({_problem(exc)})") from None
    try:
        array = RestrictedUnpickler(fh, source=source).load()
    except VprError:
        raise
    except Exception as exc:
        raise VprError(f"{source}: corrupt pickled object array ({type(exc).__name__}: {_problem(exc)})") from None
    if not isinstance(array, np.ndarray):
        raise VprError(f"{source}: the pickle holds a {type(array).__name__}, not a numpy array")
    if tuple(array.shape) != tuple(shape):
        raise VprError(f"{source}: header says shape {shape} but the pickled array has shape {array.shape}")
    return array


def _check_data_size(fh: IO[bytes], shape: tuple[int, ...], dtype: np.dtype, source: str) -> None:
    """Refuse a header whose shape needs more bytes than the file holds, before anything is allocated."""
    if any(n < 0 for n in shape):
        raise VprError(f"{source}: not a readable .npy file (negative dimension in shape {shape})")
    need = math.prod(shape) * dtype.itemsize
    start = fh.tell()
    have = fh.seek(0, io.SEEK_END) - start
    if need > have:
        raise VprError(f"{source}: header says shape {shape} of {dtype} ({need} bytes) but the file holds only "
                       f"{have} bytes of data (truncated or corrupt)")


def load_npy(path: Path | str) -> np.ndarray:
    """The array stored in a .npy file; object arrays via the restricted unpickler."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            return _read(fh, str(path))
    except FileNotFoundError:
        raise VprError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise VprError(f"{path}: is a folder, not a .npy file") from None
    except PermissionError:
        raise VprError(f"{path}: permission denied") from None


def load_npz(path: Path | str) -> dict[str, np.ndarray]:
    """Every member of a .npz archive (name without `.npy`), each read as `load_npy` would."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as zf:
            out = {}
            for info in zf.infolist():
                if info.is_dir():
                    continue
                key = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
                out[key] = _read(io.BytesIO(zf.read(info)), f"{path}[{_shown(key)}]")
            return out
    except FileNotFoundError:
        raise VprError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise VprError(f"{path}: is a folder, not a .npz file") from None
    except PermissionError:
        raise VprError(f"{path}: permission denied") from None
    except VprError:
        raise
    except Exception as exc:  # zipfile on hostile bytes: BadZipFile, zlib.error, NotImplementedError, ...
        raise VprError(f"{path}: not a readable .npz archive ({_problem(exc)})") from None
