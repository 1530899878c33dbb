"""Reading .npy / .npz files without letting a pickle run code or allocate what the file cannot hold.

VPR-Bench ships object arrays pickled by Python 2 (`encoding='latin1'`). `np.load(...,
allow_pickle=True)` would execute whatever callable such a pickle names, so object arrays
are read here with an unpickler that admits only numpy array, dtype and scalar
reconstruction and plain builtin containers; any other global is refused with a
`VprError` naming the file and the global. Arrays without Python objects are read by
numpy with `allow_pickle=False`.

Nothing a file names is allocated before it is checked against the file's size (see
docs/methods.md §8):
- a header whose shape needs more bytes than the file holds is refused;
- while unpickling, every array the pickle builds (sub-array dtypes such as
  `dtype(('O', (16384, 8192)))` included) and every container a builtin call copies is
  charged to a budget of ALLOCATION_PER_BYTE bytes per byte of pickle, and refused before
  numpy allocates it once the budget is spent;
- the loaded structure's implied element count, shared sub-lists counted each time they
  are referenced (a pickle can reference one list a million times at two bytes a time),
  must stay within ELEMENTS_PER_BYTE elements per byte of pickle, so converting it to a
  matrix cannot blow up either.
The pure-Python unpickler is used (the C one grows its memo to any index a 9-byte pickle
names). Whatever the header parser or the unpickler raise on hostile bytes becomes a
one-line `VprError`.
"""

from __future__ import annotations

import _compat_pickle
import builtins
import io
import math
import pickle
import struct
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any, ClassVar

import numpy as np
from numpy.lib import format as npformat

from ..errors import VprError, opening
from ..limits import CountingReader, shown_bytes
from .npz import NpzArchive, npz_archive

try:  # numpy >= 2
    from numpy._core import multiarray as _multiarray
    from numpy._core import numeric as _numeric
except ImportError:  # pragma: no cover - numpy 1.x
    from numpy.core import multiarray as _multiarray  # type: ignore[no-redef]
    from numpy.core import numeric as _numeric  # type: ignore[no-redef]

ALLOCATION_PER_BYTE = 8  # an object array spends an 8-byte pointer per element; an element costs >= 1 pickle byte
ALLOCATION_SLACK = 1 << 20
ELEMENTS_PER_BYTE = 2  # every element of a plain pickle costs at least one byte (ints, None, memo refs: 1-5)
ELEMENTS_SLACK = 4096
_BUILTINS = ("list", "dict", "tuple", "set", "frozenset", "str", "int", "float", "complex", "bool", "bytes",
             "bytearray")
_CONTAINERS = (list, tuple, set, frozenset, dict)


class _NdarrayClass:
    """Stands for `numpy.ndarray` in a pickle: numpy's pickles only pass it to `_reconstruct`.

    Calling the real class from a pickle (`ndarray(shape)`) would allocate an uninitialised
    array of any size the pickle names; this stand-in cannot be called.
    """


_NDARRAY = _NdarrayClass()


def dtype_bytes(dtype: np.dtype) -> int:
    """Bytes one element of `dtype` really takes, from its sub-array shape and fields.

    A pickle can BUILD a dtype whose `itemsize` says 8 while its sub-array is 16384 x 8192
    objects; numpy allocates by the sub-array, so that is what is counted.
    """
    need = dtype.itemsize
    if dtype.subdtype is not None:
        base, shape = dtype.subdtype
        need = max(need, math.prod(shape) * dtype_bytes(base))
    if dtype.fields:
        need = max(need, sum(dtype_bytes(f[0]) for f in dtype.fields.values()))
    return need


def _dtypes_in(value: Any, depth: int = 0) -> list[np.dtype]:
    """The dtypes inside the (nested tuple/list/dict) arguments of a call."""
    if isinstance(value, np.dtype):
        found = [value]
        for field in (value.fields or {}).values():
            found += _dtypes_in(field[0], depth + 1)
        if value.subdtype is not None:
            found += _dtypes_in(value.subdtype[0], depth + 1)
        return found
    if depth > 32 or not isinstance(value, tuple | list | dict):
        return []
    items = list(value.items()) if isinstance(value, dict) else value
    return [d for item in items for d in _dtypes_in(item, depth + 1)]


class RestrictedUnpickler(pickle._Unpickler):  # type: ignore[name-defined,misc]
    """An unpickler whose `find_class` admits only plain data, charging what it builds to a budget."""

    dispatch: ClassVar[dict[int, Callable[[Any], None]]] = dict(pickle._Unpickler.dispatch)  # type: ignore[attr-defined,misc]
    stack: list[Any]  # the pure-Python unpickler's state, set by load()
    read: Callable[[int], bytes]
    append: Callable[[Any], None]

    def __init__(self, file: IO[bytes], *, source: str, size: int):
        super().__init__(file, encoding="latin1", fix_imports=True)
        self.source, self.size = source, size
        self.limit = ALLOCATION_PER_BYTE * size + ALLOCATION_SLACK
        self.spent = 0
        self.fresh: dict[int, Any] = {}  # id -> array or dtype built by this pickle whose state may still be set
        self.bound: dict[int, Any] = {}  # dtypes an array or another dtype already uses (by id): never rebuilt
        self.allowed = self._allowed()

    # --- the budget -------------------------------------------------------------------

    def charge(self, nbytes: int, what: str) -> None:
        self.spent += nbytes
        if self.spent > self.limit:
            raise VprError(f"{self.source}: {what} needs {shown_bytes(nbytes)}, more than a {self.size}-byte pickle "
                           f"can hold ({shown_bytes(self.limit)} at most); refused before allocating it "
                           "(corrupt or hostile file)")

    def _bind(self, *values: Any) -> None:
        for d in _dtypes_in(values):
            self.bound[id(d)] = d  # kept alive, so its id cannot be reused by a new dtype
            self.fresh.pop(id(d), None)

    # --- the globals a pickle may name ------------------------------------------------

    def _allowed(self) -> dict[tuple[str, str], Any]:
        array_globals = {"_reconstruct": self._reconstruct, "scalar": self._scalar}
        builtin_calls = {("builtins", name): self._builtin(getattr(builtins, name)) for name in _BUILTINS}
        return {
            ("numpy", "ndarray"): _NDARRAY,
            ("numpy", "dtype"): self._dtype,
            ("numpy.core.numeric", "_frombuffer"): self._frombuffer,
            ("numpy._core.numeric", "_frombuffer"): self._frombuffer,
            ("_codecs", "encode"): self._codecs_encode,
            **{(mod, name): obj for name, obj in array_globals.items()
               for mod in ("numpy.core.multiarray", "numpy._core.multiarray")},
            **builtin_calls,
        }

    def _reconstruct(self, subtype: object, shape: object, dtype: object) -> np.ndarray:
        """numpy's `_reconstruct(ndarray, (0,), b'b')`; BUILD then sets the real data (checked there)."""
        if subtype is not _NDARRAY or not isinstance(shape, tuple) or len(shape) > 32 \
                or not all(isinstance(n, int) and 0 <= n <= 1 for n in shape):
            raise pickle.UnpicklingError("numpy _reconstruct called with other arguments than numpy's pickles use")
        self._bind(dtype)
        as_dtype = np.dtype(dtype)  # type: ignore[call-overload]
        self.charge(math.prod(shape) * dtype_bytes(as_dtype), f"an array of {as_dtype}")
        array = _multiarray._reconstruct(np.ndarray, shape, dtype)
        self.fresh[id(array)] = array
        return array  # type: ignore[no-any-return,return-value]

    def _dtype(self, *args: Any) -> np.dtype:
        self._bind(args)
        made = np.dtype(*args)
        if len(args) >= 3 and args[2] in (True, 1) and id(made) not in self.bound:  # copy=True (Python 2: 1): a new instance
            self.fresh[id(made)] = made
        return made

    def _scalar(self, dtype: object, *args: Any) -> Any:
        if not isinstance(dtype, np.dtype):
            raise pickle.UnpicklingError("numpy scalar called without a dtype")
        self._bind(dtype)
        self.charge(dtype_bytes(dtype), f"a scalar of {dtype}")
        return _multiarray.scalar(dtype, *args)

    def _frombuffer(self, buffer: object, dtype: object, shape: object, order: object) -> np.ndarray:
        if not isinstance(buffer, bytes | bytearray):
            raise pickle.UnpicklingError("numpy _frombuffer called without a bytes buffer")
        self._bind(dtype)
        return _numeric._frombuffer(buffer, dtype, shape, order)  # type: ignore[attr-defined,no-any-return,return-value]

    def _codecs_encode(self, text: object, encoding: str = "utf-8") -> bytes:
        """`_codecs.encode` as Python 3 pickles bytes at protocol <= 2, limited to latin-1 text."""
        if not isinstance(text, str) or not isinstance(encoding, str) \
                or encoding.replace("_", "-").lower() not in ("latin1", "latin-1"):
            raise pickle.UnpicklingError(f"_codecs.encode({type(text).__name__}, {encoding!r}) is not plain data")
        self.charge(len(text), "a bytes object")
        return text.encode("latin1")

    def _builtin(self, kind: type) -> Callable[..., Any]:
        """`list(x)`, `set(x)`, `bytes(x)`, `str(b, enc)`, ...: from data only, their copies charged.

        `bytearray(2**40)` would allocate the size a pickle names, `str(nested_list)` a repr of
        any size: ints are refused as the argument of bytes/bytearray, str takes only text.
        """
        def make(*args: Any) -> Any:
            first = args[0] if args else None
            if kind in (bytes, bytearray) and isinstance(first, int):
                raise pickle.UnpicklingError(f"{kind.__name__}(int) is not plain data")
            if kind is str and args and not isinstance(first, str | bytes | bytearray):
                raise pickle.UnpicklingError(f"str({type(first).__name__}) is not plain data")
            if kind in (int, float, complex, bool) and not all(
                    isinstance(a, str | bytes | int | float | complex) for a in args):
                raise pickle.UnpicklingError(f"{kind.__name__}() of a container is not plain data")
            self.charge(8 * sum(len(a) for a in args if hasattr(a, "__len__")), f"a {kind.__name__}")
            return kind(*args)
        return make

    def find_class(self, module: str, name: str) -> Any:
        # Python 2 names (`__builtin__`, `copy_reg`) as the standard unpickler maps them
        if (module, name) in _compat_pickle.NAME_MAPPING:
            module, name = _compat_pickle.NAME_MAPPING[(module, name)]
        module = _compat_pickle.IMPORT_MAPPING.get(module, module)
        obj = self.allowed.get((module, name))
        if obj is None:
            raise VprError(f"{self.source}: refuses to load {_shown(module + '.' + name)}: pickles can run code, and this one "
                           "holds more than numpy arrays and plain containers")
        return obj

    def persistent_load(self, pid: Any) -> Any:
        raise VprError(f"{self.source}: refuses to load a persistent id: pickles can run code")

    # --- opcodes that allocate --------------------------------------------------------

    def load_build(self) -> None:
        """BUILD: set the state of an array or dtype this pickle just made, once, within the budget."""
        state = self.stack.pop()
        inst = self.stack[-1]
        if self.fresh.pop(id(inst), None) is not inst:
            raise pickle.UnpicklingError(f"BUILD on a {type(inst).__name__} that is not a new numpy array or dtype")
        if isinstance(inst, np.dtype):
            self._bind(state)
            inst.__setstate__(state)  # type: ignore[attr-defined]
            return
        if not isinstance(state, tuple) or len(state) not in (4, 5):
            raise pickle.UnpicklingError("array state is not numpy's (version, shape, dtype, fortran, data)")
        shape, dtype, data = state[-4], state[-3], state[-1]
        if not isinstance(shape, tuple) or not all(isinstance(n, int) and n >= 0 for n in shape) \
                or not isinstance(dtype, np.dtype):
            raise pickle.UnpicklingError("array state has no valid shape and dtype")
        self._bind(dtype)
        self.charge(math.prod(shape) * dtype_bytes(dtype), f"an array of shape {shape} and dtype {dtype}")
        if dtype.hasobject and not isinstance(data, list):
            raise pickle.UnpicklingError("an object array's state must list its elements")
        inst.__setstate__(state)

    def load_bytearray8(self) -> None:
        """BYTEARRAY8 preallocates the length it reads: not beyond what the file still holds."""
        (size,) = struct.unpack("<Q", self.read(8))
        self.charge(size, "a bytearray")
        buffer = bytearray(self.read(size))
        if len(buffer) != size:
            raise pickle.UnpicklingError("pickle data was truncated")
        self.append(buffer)

    dispatch[pickle.BUILD[0]] = load_build
    dispatch[pickle.BYTEARRAY8[0]] = load_bytearray8


def implied_elements(root: object, source: str, limit: int) -> int:
    """Elements `root` holds with every shared sub-object counted at each reference.

    Iterative (a list nested 100000 deep is fine), each distinct object visited once, so
    the walk costs what the pickle's bytes could build; a cycle is refused.
    """
    sizes: dict[int, int] = {}
    keep: list[object] = []  # ids stay unique while the objects are alive
    open_ids: set[int] = set()
    stack: list[tuple[object, bool]] = [(root, False)]
    while stack:
        obj, done = stack.pop()
        children = _children(obj)
        if children is None:
            continue
        key = id(obj)
        if done:
            open_ids.discard(key)
            sizes[key] = 1 + sum(sizes[id(c)] if id(c) in sizes else _leaf(c) for c in children)
            keep.append(obj)
            continue
        if key in sizes:
            continue
        if key in open_ids:
            raise VprError(f"{source}: the pickled data contains itself (a reference cycle); not an array of numbers")
        open_ids.add(key)
        stack.append((obj, True))
        stack.extend((c, False) for c in children if _children(c) is not None and id(c) not in sizes)
    total = sizes.get(id(root), _leaf(root))
    if total > limit:
        raise VprError(f"{source}: the pickled data implies {total} elements (shared lists counted at every use), "
                       f"more than the file's bytes can hold ({limit} at most); corrupt or hostile file")
    return total


def _children(obj: object) -> list[object] | None:
    """The elements of a container or object array; None for leaves."""
    if isinstance(obj, np.ndarray):
        if not obj.dtype.hasobject:
            return None
        if obj.dtype.fields:
            return [obj[name] for name in obj.dtype.fields]
        return list(obj.reshape(-1)) if obj.dtype.subdtype is None else list(np.asarray(obj).reshape(-1))
    if isinstance(obj, dict):
        return [*obj.keys(), *obj.values()]
    if isinstance(obj, _CONTAINERS):
        return list(obj)
    return None


def _leaf(obj: object) -> int:
    if isinstance(obj, np.ndarray):
        return max(1, obj.size)
    if isinstance(obj, str | bytes | bytearray):
        return 1 + len(obj) // 8
    return 1


def _shown(text: str) -> str:
    """`text` as is when printable, else its repr (a message stays one line)."""
    return text if text.isprintable() else repr(text)


def _problem(exc: BaseException) -> str:
    """The first line of an exception's message (decoders' messages may span lines)."""
    lines = str(exc).strip().splitlines()
    return _shown(lines[0]) if lines else type(exc).__name__


def read_npy(fh: IO[bytes], source: str, size: int) -> np.ndarray:
    """The array in the `size`-byte .npy stream `fh` (a file, or an archive member being inflated)."""
    # numpy's header parser and the unpickler decode untrusted bytes, so any exception they
    # raise (ValueError, TokenError, RecursionError, OverflowError, ...) means a corrupt file
    reader = CountingReader(fh, size, source)
    try:
        version = npformat.read_magic(reader)  # type: ignore[arg-type]
        if version == (1, 0):
            shape, fortran, dtype = npformat.read_array_header_1_0(reader)  # type: ignore[arg-type]
        elif version in ((2, 0), (3, 0)):  # 3.0 differs only by a UTF-8 header (field names are ASCII)
            shape, fortran, dtype = npformat.read_array_header_2_0(reader)  # type: ignore[arg-type]
        else:
            raise ValueError(f"unsupported .npy format version {version[0]}.{version[1]}")
    except Exception as exc:
        raise VprError(f"{source}: not a readable .npy file ({_problem(exc)})") from None
    have = reader.left
    if any(n < 0 for n in shape):
        raise VprError(f"{source}: not a readable .npy file (negative dimension in shape {shape})")
    if dtype.subdtype is not None:  # numpy writes sub-array dtypes as extra dimensions, never like this
        raise VprError(f"{source}: not a readable .npy file (header dtype {dtype} is a sub-array)")
    if not dtype.hasobject:
        need = math.prod(shape) * dtype_bytes(dtype)
        if need > have:
            raise VprError(f"{source}: header says shape {shape} of {dtype} ({need} bytes) but the file holds only "
                           f"{have} bytes of data (truncated or corrupt)")
        try:
            return np.asarray(_read_plain(reader, fh, shape, fortran, dtype))
        except MemoryError:
            raise VprError(f"{source}: the array ({shape} of {dtype}) does not fit in memory") from None
        except Exception as exc:
            raise VprError(f"{source}: corrupt .npy data ({_problem(exc)})") from None
    if math.prod(shape) > have:  # every element costs at least one byte of pickle
        raise VprError(f"{source}: header says {math.prod(shape)} objects (shape {shape}) but the file holds only "
                       f"{have} bytes of pickle (truncated, corrupt or hostile)")
    try:
        array = RestrictedUnpickler(reader, source=source, size=have).load()  # type: ignore[arg-type]
    except VprError:
        raise
    except Exception as exc:
        raise VprError(f"{source}: corrupt pickled object array ({type(exc).__name__}: {_problem(exc)})") from None
    if not isinstance(array, np.ndarray):
        raise VprError(f"{source}: the pickle holds a {type(array).__name__}, not a numpy array")
    if tuple(array.shape) != tuple(shape):
        raise VprError(f"{source}: header says shape {shape} but the pickled array has shape {array.shape}")
    implied_elements(array, source, ELEMENTS_PER_BYTE * have + ELEMENTS_SLACK)
    return array


def _read_plain(reader: CountingReader, fh: IO[bytes], shape: tuple[int, ...], fortran: bool,
                dtype: np.dtype) -> np.ndarray:
    """A header-checked array without objects: numpy's fast path for files, chunks for streams."""
    count = math.prod(shape)
    if isinstance(fh, io.BufferedReader | io.FileIO):
        array = np.fromfile(fh, dtype=dtype, count=count)
    else:
        array = _read_chunks(reader, dtype, count)
    if array.size != count:
        raise ValueError(f"the data ends after {array.size} of {count} elements")
    if fortran:
        return array.reshape(shape[::-1]).transpose()
    return array.reshape(shape)


def _read_chunks(reader: CountingReader, dtype: np.dtype, count: int) -> np.ndarray:
    array = np.empty(count, dtype=dtype)
    flat = array.view(np.uint8).reshape(-1) if count and dtype.itemsize else np.zeros(0, np.uint8)
    at = 0
    while at < flat.size:
        got = reader.readinto(flat[at:at + (1 << 20)].data)
        if not got:
            break
        at += got
    if at != flat.size:
        raise ValueError(f"the data ends after {at} of {flat.size} bytes")
    return array


def load_npy(path: Path | str) -> np.ndarray:
    """The array stored in a .npy file; object arrays via the restricted unpickler."""
    path = Path(path)
    with opening(path, ".npy file"), open(path, "rb") as fh:
        size = fh.seek(0, 2)
        fh.seek(0)
        return read_npy(fh, str(path), size)


def load_npz(path: Path | str, *, max_ratio: float | None = None) -> NpzArchive:
    """The members of a .npz archive by name (without `.npy`); each is inflated, within bounds,
    and read as `load_npy` would only when it is looked up."""
    return npz_archive(path, read_npy, max_ratio=max_ratio)

