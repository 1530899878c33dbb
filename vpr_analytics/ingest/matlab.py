"""MATLAB .mat files, read with bounded memory: variables listed from headers, one loaded on lookup.

`load_mat(path)` is a mapping from variable name to array, like `load_npz`'s archive:
opening it reads headers only, and looking a name up loads that one variable. A struct
variable's fields appear as `STRUCT.FIELD` (e.g. `GT.GThard`, the layout VPR_Tutorial's
MATLAB code saves), nested structs as `A.B.FIELD` (to depth 4); cell arrays, strings and
objects are listed but refused when chosen; sparse matrices are made dense.

scipy's loadmat allocates what a variable's header declares (a 100-byte file declaring a
30000 x 30000 cell array costs 7 GB) and inflates compressed variables to their declared
size. So, for a v5/v7 file: every compressed variable is inflated once, as a stream, and
refused beyond `--max-ratio` times its compressed size while its headers (struct fields
included) are read; the chosen variable must be numeric or logical with no more elements
than its bytes can hold, a sparse one no larger once dense than `--max-ratio` times its
bytes; and only that variable's bytes go to scipy. v7.3 files (HDF5) are read with h5py
when it is installed, else a clear error; a dataset is read only when its declared size is
within `--max-ratio` of the bytes HDF5 stores for it, and transposed back to MATLAB's shape
(HDF5 stores it column-major). Level 4 files are listed by scipy (no compression there).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from ..errors import VprError, opening
from ..limits import MAX_RATIO, shown_bytes
from .lazy import LazyArrays

MAX_DEPTH = 4  # struct nesting followed; deeper fields are not listed
HEADER = 128
MI_INT8, MI_INT32, MI_UINT32, MI_MATRIX, MI_COMPRESSED = 1, 5, 6, 14, 15
CLASSES = {1: "cell", 2: "struct", 3: "object", 4: "char", 5: "sparse", 6: "double", 7: "single", 8: "int8",
           9: "uint8", 10: "int16", 11: "uint16", 12: "int32", 13: "uint32", 14: "int64", 15: "uint64",
           16: "function", 17: "opaque"}
NUMERIC = {"double", "single", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "logical"}
LOGICAL_FLAG, COMPLEX_FLAG = 0x200, 0x800
STEP = 1 << 20  # bytes inflated or skipped at a time


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else type(exc).__name__


def _article(cls: str) -> str:
    return f"an {cls}" if cls[:1] in "aeiou" else f"a {cls}"


def _shape(dims: tuple[int, ...]) -> str:
    return " x ".join(map(str, dims)) or "0"


class Corrupt(Exception):
    """Headers that do not parse (turned into one VprError naming the file)."""


# --- v5 / v7: a stream over one top-level element, raw or inflated ------------------------------

class _Stream:
    """The bytes of one top-level element; a compressed one inflated in steps, counted against a limit."""

    def __init__(self, fh: IO[bytes], start: int, nbytes: int, compressed: bool, max_ratio: float, what: str):
        fh.seek(start)
        self.fh, self.left, self.what, self.nbytes, self.max_ratio = fh, nbytes, what, nbytes, max_ratio
        self.inflater = zlib.decompressobj() if compressed else None
        self.limit = int(max_ratio * max(nbytes, 1))
        self.produced = 0  # bytes inflated so far
        self.pos = 0  # bytes handed out or skipped
        self.buffer = b""  # produced, not yet handed out

    def _next(self) -> bytes:
        """The next bytes of the element (empty at its end), inflated ones counted against the limit."""
        if self.buffer:
            data, self.buffer = self.buffer, b""
            return data
        if self.inflater is None:
            data = self.fh.read(min(self.left, STEP)) if self.left > 0 else b""
            self.left -= len(data)
            return data
        data = b""
        while not data:
            if self.inflater.unconsumed_tail:
                data = self.inflater.decompress(self.inflater.unconsumed_tail, STEP)
            elif self.left > 0 and not self.inflater.eof:
                chunk = self.fh.read(min(self.left, STEP))
                if not chunk:
                    return b""
                self.left -= len(chunk)
                data = self.inflater.decompress(chunk, STEP)
            else:
                return b""
        self.produced += len(data)
        if self.produced > self.limit:
            raise VprError(f"{self.what} inflates to more than {shown_bytes(self.limit)} from {self.nbytes} "
                           f"compressed bytes, above --max-ratio {self.max_ratio:g} (a decompression bomb?)")
        return data

    def _take(self, n: int, into: memoryview | None = None) -> int:
        """Pass over up to `n` bytes, copying them `into` a buffer when given; how many there were."""
        done = 0
        while done < n:
            data = self._next()
            if not data:
                break
            if len(data) > n - done:
                data, self.buffer = data[:n - done], data[n - done:]
            if into is not None:
                into[done:done + len(data)] = data
            done += len(data)
        self.pos += done
        return done

    def read(self, n: int) -> bytes:
        """Exactly `n` bytes, else Corrupt (the element ends early)."""
        out = bytearray(n)
        self.readinto(memoryview(out))
        return bytes(out)

    def readinto(self, view: memoryview) -> None:
        """Fill `view` exactly, else Corrupt."""
        if self._take(len(view), view) < len(view):
            raise Corrupt(f"ends after {self.pos} bytes, inside a header")

    def skip(self, n: int) -> None:
        """Pass over `n` bytes (inflating them, counted, without keeping them); fewer at the end."""
        self._take(n)

    def drain(self) -> None:
        """Pass over the rest of the element (a compressed one is inflated to its end, counted)."""
        while True:
            before = self.pos
            self.skip(STEP)
            if self.pos == before:
                return


@dataclass
class Entry:
    """One listed variable: its class, declared shape, and where its element lies."""

    name: str
    cls: str
    dims: tuple[int, ...]
    top: int = 0  # v5: file offset of the top-level element holding it
    offset: int = 0  # v5: offset of the miMATRIX content within that element's (inflated) bytes
    nbytes: int = 0  # v5: bytes of the miMATRIX content; v7.3: bytes HDF5 stores
    name_span: tuple[int, int] = (0, 0)  # v5: the name subelement within the content
    depth: int = 0  # v5: 0 for a variable, 1 for a field of one, ...
    children: list[Entry] = field(default_factory=list)

    @property
    def elements(self) -> int:
        return int(np.prod(self.dims, dtype=object)) if self.dims else 0


def _subelement(s: _Stream, order: str, end: int) -> tuple[int, bytes]:
    """The next data subelement (type, data), small format included, within `end`."""
    raw = s.read(8)
    kind, n = struct.unpack(order + "II", raw)
    if kind >> 16:  # small data element: up to 4 bytes of data in the tag itself
        size = kind >> 16
        if size > 4:
            raise Corrupt(f"a small data element of {size} bytes")
        return kind & 0xFFFF, raw[4:4 + size]
    if s.pos + n > end:
        raise Corrupt(f"a subelement of {n} bytes overruns its matrix")
    data = s.read(n)
    s.skip(-n % 8)
    return kind, data


def _matrix(s: _Stream, order: str, nbytes: int, name: str | None, depth: int, top: int) -> Entry:
    """The header of the miMATRIX whose content (`nbytes`) starts here; struct fields recursed into."""
    start = s.pos
    end = start + nbytes
    if nbytes == 0:  # an empty matrix (e.g. an empty cell element)
        return Entry(name or "", "double", (0, 0), top, start, 0, depth=depth)
    kind, flags = _subelement(s, order, end)
    if kind != MI_UINT32 or len(flags) != 8:
        raise Corrupt("a matrix without its array flags")
    word = struct.unpack(order + "I", flags[:4])[0]
    cls = CLASSES.get(word & 0xFF, f"class-{word & 0xFF}")
    if cls == "opaque":  # function handles, objects of classdef: no dims follow
        return Entry(name or "", cls, (), top, start, nbytes, depth=depth)
    if word & LOGICAL_FLAG and cls not in ("sparse",):
        cls = "logical"
    kind, raw_dims = _subelement(s, order, end)
    if kind != MI_INT32 or not raw_dims or len(raw_dims) % 4:
        raise Corrupt("a matrix without its dimensions")
    dims = tuple(int(d) for d in struct.unpack(order + f"{len(raw_dims) // 4}i", raw_dims))
    if any(d < 0 for d in dims):
        raise Corrupt(f"negative dimensions {dims}")
    name_start = s.pos - start
    kind, raw_name = _subelement(s, order, end)
    if kind != MI_INT8:
        raise Corrupt("a matrix without its name")
    entry = Entry(name if name is not None else raw_name.decode("latin-1"), cls, dims, top, start, nbytes,
                  (name_start, s.pos - start), depth)
    if cls == "sparse":
        entry.cls = "sparse logical" if word & LOGICAL_FLAG else "sparse complex" if word & COMPLEX_FLAG else cls
    if cls == "struct" and entry.elements == 1 and depth < MAX_DEPTH:
        _, raw_len = _subelement(s, order, end)
        width = struct.unpack(order + "i", raw_len[:4].ljust(4, b"\0"))[0]
        _, raw_fields = _subelement(s, order, end)
        if width <= 0 or len(raw_fields) % width:
            raise Corrupt("struct field names that do not fit their length")
        fields = [raw_fields[i:i + width].split(b"\0", 1)[0].decode("latin-1")
                  for i in range(0, len(raw_fields), width)]
        for f in fields:
            kind, size = struct.unpack(order + "II", s.read(8))
            if kind != MI_MATRIX or s.pos + size > end:
                raise Corrupt(f"field {f} of {entry.name} is not a matrix within the struct")
            child_start = s.pos
            entry.children.append(_matrix(s, order, size, f"{entry.name}.{f}", depth + 1, top))
            s.skip(child_start + size - s.pos)
    s.skip(end - s.pos)
    return entry


def _v5_entries(path: Path, fh: IO[bytes], order: str, max_ratio: float) -> list[Entry]:
    """Every top-level variable of a v5 file, each compressed one inflated once (counted)."""
    size = fh.seek(0, 2)
    out: list[Entry] = []
    pos, index = HEADER, 0
    while pos + 8 <= size:
        fh.seek(pos)
        kind, nbytes = struct.unpack(order + "II", fh.read(8))
        if kind >> 16:  # a small data element at top level: nothing to list
            pos += 8
            continue
        what = f"{path}: variable {index + 1}"
        if kind in (MI_MATRIX, MI_COMPRESSED):
            s = _Stream(fh, pos + 8, min(nbytes, size - pos - 8), kind == MI_COMPRESSED, max_ratio, what)
            try:
                inner = nbytes
                if kind == MI_COMPRESSED:
                    inner_kind, inner = struct.unpack(order + "II", s.read(8))
                    if inner_kind != MI_MATRIX:
                        s.drain()  # compressed data that is not a matrix: counted, not listed
                        inner = -1
                entry = _matrix(s, order, inner, None, 0, pos) if inner >= 0 else None
                s.drain()
                if entry is not None:
                    _cap(entry, s.pos)  # a matrix declaring more bytes than the element holds gets what it holds
                    out.append(entry)
            except Corrupt as exc:
                raise VprError(f"{what}: not a readable MATLAB .mat variable ({exc})") from None
            except zlib.error as exc:
                raise VprError(f"{what}: not a readable MATLAB .mat variable (zlib: {_first_line(exc)})") from None
        pos += 8 + nbytes + (0 if kind == MI_COMPRESSED else -nbytes % 8)
        index += 1
    return out


def _cap(entry: Entry, available: int) -> None:
    entry.nbytes = max(0, min(entry.nbytes, available - entry.offset))
    for child in entry.children:
        _cap(child, available)


def _listed(entries: list[Entry]) -> Iterator[Entry]:
    """The variables offered by name: 1 x 1 structs stand for their fields; MATLAB's own are hidden."""
    for e in entries:
        if not e.name or e.name.startswith("__"):
            continue
        if e.cls == "struct":
            yield from _listed(e.children)
        else:
            yield e


def _v5_load(path: Path, header: bytes, order: str, entry: Entry, max_ratio: float) -> Any:
    """The one variable `entry`: a top-level one read by scipy from the file, a struct field from a
    file made of its bytes alone (renamed x), so that its siblings are never loaded."""
    import scipy.io

    if entry.depth == 0:
        return scipy.io.loadmat(path, variable_names=[entry.name])[entry.name]
    a, b = entry.name_span
    name = struct.pack(order + "I", (1 << 16) | MI_INT8) + b"x\0\0\0"  # small format: miINT8, 1 byte
    size = entry.nbytes - (b - a) + len(name)
    blob = bytearray(HEADER + 8 + size)
    blob[:HEADER] = header[:116] + b"\0" * 8 + header[124:]  # no subsystem data in the new file
    blob[HEADER:HEADER + 8] = struct.pack(order + "II", MI_MATRIX, size)
    view, at = memoryview(blob), HEADER + 8
    with opening(path, ".mat file"), open(path, "rb") as fh:
        fh.seek(entry.top)
        kind, nbytes = struct.unpack(order + "II", fh.read(8))
        s = _Stream(fh, entry.top + 8, nbytes, kind == MI_COMPRESSED, max_ratio, f"{path}: {entry.name}")
        s.skip(entry.offset)
        s.readinto(view[at:at + a])  # array flags and dimensions
        s.skip(b - a)  # the field's own (empty) name
        view[at + a:at + a + len(name)] = name
        s.readinto(view[at + a + len(name):])
    return scipy.io.loadmat(_Memory(view), variable_names=["x"])["x"]


class _Memory:
    """A read-only file over a buffer, without copying it (as io.BytesIO would)."""

    def __init__(self, view: memoryview):
        self.view, self.at = view, 0

    def read(self, n: int | None = -1) -> bytes:
        end = len(self.view) if n is None or n < 0 else min(self.at + n, len(self.view))
        out = bytes(self.view[self.at:end])
        self.at = end
        return out

    def seek(self, offset: int, whence: int = 0) -> int:
        base = (0, self.at, len(self.view))[whence]
        self.at = max(0, min(base + offset, len(self.view)))
        return self.at

    def tell(self) -> int:
        return self.at


# --- the mapping ---------------------------------------------------------------------------------

class MatFile(LazyArrays[Entry]):
    """Variable name -> array of one .mat file, each loaded on lookup within the bounds."""

    def __init__(self, path: Path, version: str, entries: dict[str, Entry], max_ratio: float,
                 header: bytes = b"", order: str = "<"):
        super().__init__(path, entries, max_ratio)
        self.version, self.header, self.order = version, header, order

    def __getitem__(self, key: str) -> np.ndarray:
        e = self.entries[key]
        base = e.cls.split()[0]
        if base not in NUMERIC and base != "sparse":
            raise VprError(f"{self.path}: variable {key} is {_article(e.cls)} array, not a numeric matrix")
        try:
            if self.version == "7.3":
                return _h5_load(self.path, e, self.max_ratio)
            self._check_size(e)
            if self.version == "4":
                import scipy.io

                value = scipy.io.loadmat(self.path, variable_names=[key])[key]
            else:
                value = _v5_load(self.path, self.header, self.order, e, self.max_ratio)
            if hasattr(value, "toarray") and hasattr(value, "nnz"):  # a MATLAB sparse matrix (scipy.sparse)
                value = value.toarray()
            return np.asarray(value)
        except VprError:
            raise
        except MemoryError:
            raise VprError(f"{self.path}: variable {key} does not fit in memory") from None
        except Exception as exc:  # scipy / h5py decoding hostile bytes
            raise VprError(f"{self.path}: variable {key} is not readable ({type(exc).__name__}: "
                           f"{_first_line(exc)})") from None

    def _check_size(self, e: Entry) -> None:
        room = e.nbytes if self.version != "4" else self.path.stat().st_size
        if e.cls.startswith("sparse"):
            dense = e.elements * {"sparse logical": 1, "sparse complex": 16}.get(e.cls, 8)
            if dense > self.max_ratio * max(room, 1):
                raise VprError(f"{self.path}: sparse variable {e.name} is {_shape(e.dims)}: {shown_bytes(dense)} "
                               f"once dense, from {room} bytes, above --max-ratio {self.max_ratio:g}")
        elif e.elements > room:  # every element takes at least one byte of (inflated) data
            raise VprError(f"{self.path}: variable {e.name} declares {_shape(e.dims)} = {e.elements} elements but "
                           f"holds {room} bytes of data (corrupt or hostile)")


def load_mat(path: Path | str, *, max_ratio: float | None = None) -> MatFile:
    """The variables of the .mat file at `path`, listed from their headers (nothing is loaded yet)."""
    path = Path(path)
    ratio = MAX_RATIO if max_ratio is None else max_ratio
    with opening(path, ".mat file"):
        with open(path, "rb") as fh:
            head = fh.read(HEADER)
            if len(head) == HEADER and head[126:128] in (b"IM", b"MI"):
                order = "<" if head[126:128] == b"IM" else ">"
                version = struct.unpack(order + "H", head[124:126])[0]
                if version == 0x0200:  # v7.3: an HDF5 file behind the header
                    return _h5_open(path, ratio)
                if version == 0x0100:
                    try:
                        entries = _v5_entries(path, fh, order, ratio)
                    except struct.error as exc:
                        raise VprError(f"{path}: not a readable MATLAB .mat file ({_first_line(exc)})") from None
                    listed = {e.name: e for e in _listed(entries)}
                    return MatFile(path, "5", listed, ratio, head, order)
    return _v4_open(path, ratio)


def _v4_open(path: Path, ratio: float) -> MatFile:
    import scipy.io

    try:
        variables = scipy.io.whosmat(path)
    except NotImplementedError:  # scipy: "Please use HDF reader for matlab v7.3 files"
        return _h5_open(path, ratio)
    except Exception as exc:  # scipy / struct decoding hostile bytes
        raise VprError(f"{path}: not a readable MATLAB .mat file ({type(exc).__name__}: {_first_line(exc)})") from None
    entries = {n: Entry(n, c, tuple(int(d) for d in s)) for n, s, c in variables if not n.startswith("__")}
    return MatFile(path, "4", entries, ratio)


# --- v7.3 (HDF5) ---------------------------------------------------------------------------------

def _h5py(path: Path) -> Any:
    try:
        import h5py  # type: ignore[import-not-found]
    except ImportError:
        raise VprError(f"{path}: is a MATLAB v7.3 (HDF5) file, which needs h5py (pip install h5py), "
                       "or save it with MATLAB's -v7 option") from None
    return h5py


def _matlab_class(item: Any) -> str:
    value = item.attrs.get("MATLAB_class", b"")
    return value.decode("latin-1") if isinstance(value, bytes) else str(value)


def _h5_open(path: Path, ratio: float) -> MatFile:
    h5py = _h5py(path)
    entries: dict[str, Entry] = {}

    def walk(group: Any, prefix: str, depth: int) -> None:
        for key, item in group.items():
            if key.startswith("#"):  # "#refs#", "#subsystem#": MATLAB's internal groups
                continue
            name = f"{prefix}{key}"
            cls = _matlab_class(item)
            if isinstance(item, h5py.Dataset):
                dims = tuple(int(d) for d in reversed(item.shape))
                if "MATLAB_empty" in item.attrs:
                    dims = (0, 0)
                entries[name] = Entry(name, cls or ("double" if item.dtype.kind in "biuf" else "unknown"), dims,
                                      nbytes=int(item.id.get_storage_size()))
            elif isinstance(item, h5py.Group) and "MATLAB_sparse" in item.attrs:
                rows = int(np.asarray(item.attrs["MATLAB_sparse"]).reshape(-1)[0])
                cols = max(int(item["jc"].shape[0]) - 1, 0) if "jc" in item else 0
                stored = sum(int(item[k].id.get_storage_size()) for k in ("data", "ir", "jc") if k in item)
                entries[name] = Entry(name, "sparse logical" if cls == "logical" else "sparse", (rows, cols),
                                      nbytes=stored)
            elif isinstance(item, h5py.Group) and depth < MAX_DEPTH:
                walk(item, name + ".", depth + 1)

    try:
        with h5py.File(path, "r") as fh:
            walk(fh, "", 0)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise VprError(f"{path}: not a readable MATLAB v7.3 file ({_first_line(exc)})") from None
    return MatFile(path, "7.3", entries, ratio)


def _h5_load(path: Path, e: Entry, ratio: float) -> np.ndarray:
    h5py = _h5py(path)
    try:
        with h5py.File(path, "r") as fh:
            item = fh["/".join(e.name.split("."))]
            sparse = e.cls.startswith("sparse")
            values = item["data"] if sparse and "data" in item else None if sparse else item
            itemsize = values.dtype.itemsize if values is not None else 1
            declared = e.elements * itemsize
            if declared > ratio * max(e.nbytes, 1):
                raise VprError(f"{path}: variable {e.name} is {_shape(e.dims)}: {shown_bytes(declared)} from "
                               f"{e.nbytes} stored bytes, above --max-ratio {ratio:g} (a decompression bomb?)")
            if e.elements == 0:
                return np.zeros(e.dims)
            if sparse:
                import scipy.sparse

                jc = np.asarray(item["jc"][()], dtype=np.int64)
                ir = np.asarray(item["ir"][()], dtype=np.int64)
                data = np.asarray(values[()]) if values is not None else np.ones(ir.size)
                array = scipy.sparse.csc_matrix((data, ir, jc), shape=e.dims).toarray()
            else:
                if item.dtype.kind not in "biuf":
                    raise VprError(f"{path}: variable {e.name} holds {item.dtype}, not numbers")
                array = np.asarray(item[()]).T  # MATLAB is column-major: h5py sees the dimensions reversed
    except VprError:
        raise
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise VprError(f"{path}: variable {e.name} is not a readable MATLAB v7.3 dataset ({_first_line(exc)})") from None
    return array.astype(bool) if e.cls.endswith("logical") else array
