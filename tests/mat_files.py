"""Writing MATLAB .mat files as MATLAB does, for tests: v5 through scipy, v7.3 (HDF5) through h5py;
and v5 elements byte by byte, for what savemat cannot write (hostile headers, odd structs)."""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np


def save_v5(path: Path, variables: dict) -> Path:
    """A v5 .mat; a dict value becomes a struct (as MATLAB's `GT.GThard = ...; save gt.mat GT`)."""
    import scipy.io

    scipy.io.savemat(path, variables)
    return path


def save_v73(path: Path, variables: dict) -> Path:
    """A v7.3 .mat: an HDF5 file behind MATLAB's 512-byte header; arrays stored column-major
    (transposed), logical arrays as uint8 with MATLAB_class 'logical', structs as groups."""
    import h5py

    def put(group, name: str, value) -> None:  # type: ignore[no-untyped-def]
        if isinstance(value, dict):
            sub = group.create_group(name)
            sub.attrs["MATLAB_class"] = np.bytes_("struct")
            for k, v in value.items():
                put(sub, k, v)
            return
        a = np.asarray(value)
        cls = "logical" if a.dtype == bool else "double"
        ds = group.create_dataset(name, data=(a.astype(np.uint8) if a.dtype == bool else a.astype(np.float64)).T)
        ds.attrs["MATLAB_class"] = np.bytes_(cls)

    with h5py.File(path, "w", userblock_size=512) as fh:
        for name, value in variables.items():
            put(fh, name, value)
    text = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."
    header = text.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02" + b"IM"
    with open(path, "r+b") as fh:
        fh.write(header)
    return path


# --- v5 bytes written by hand ----------------------------------------------------------------------

HEADER_V5 = b"MATLAB 5.0 MAT-file, by hand".ljust(116, b" ") + b"\0" * 8 + struct.pack("<H", 0x0100) + b"IM"


def element(kind: int, data: bytes) -> bytes:
    """A little-endian v5 data element: type, byte count, data padded to 8 bytes."""
    return struct.pack("<II", kind, len(data)) + data + b"\0" * (-len(data) % 8)


def matrix(cls: int, dims: tuple[int, ...], name: bytes, *parts: bytes, logical: bool = False) -> bytes:
    """A miMATRIX element: array flags (class, logical bit), dimensions, name, then `parts`."""
    head = (element(6, struct.pack("<II", cls | (0x200 if logical else 0), 0))
            + element(5, struct.pack(f"<{len(dims)}i", *dims)) + element(1, name))
    return element(14, head + b"".join(parts))


def logical_matrix(a: np.ndarray, name: bytes = b"") -> bytes:
    return matrix(9, a.shape, name, element(2, a.astype(np.uint8).tobytes(order="F")), logical=True)


def struct_of(name: bytes, fields: dict[str, bytes]) -> bytes:
    """A 1 x 1 struct whose fields are the given miMATRIX elements (written without names)."""
    return b"".join(struct_chunks(name, {f: [e] for f, e in fields.items()}))


def struct_chunks(name: bytes, fields: dict[str, list[bytes]]) -> Iterator[bytes]:
    """`struct_of` as a stream of chunks, each field given as chunks (a large field is never one bytes)."""
    width = 32
    names = b"".join(f.encode().ljust(width, b"\0") for f in fields)
    length = struct.pack("<Ii", (4 << 16) | 5, width)  # small element: miINT32, 4 bytes
    head = (element(6, struct.pack("<II", 2, 0)) + element(5, struct.pack("<2i", 1, 1)) + element(1, name)
            + length + element(1, names))
    yield struct.pack("<II", 14, len(head) + sum(len(c) for chunks in fields.values() for c in chunks)) + head
    for chunks in fields.values():
        yield from chunks


def zeros_matrix_chunks(rows: int, cols: int, step: int = 1 << 20) -> list[bytes]:
    """A rows x cols double matrix of zeros (no name) as chunks; the zeros chunks are one shared object."""
    n = rows * cols * 8
    head = (element(6, struct.pack("<II", 6, 0)) + element(5, struct.pack("<2i", rows, cols)) + element(1, b"")
            + struct.pack("<II", 9, n))
    zeros = bytes(step)
    return [struct.pack("<II", 14, len(head) + n) + head] + [zeros] * (n // step) + [bytes(n % step)]


def deflated(chunks: Iterable[bytes]) -> bytes:
    """The chunks (one miMATRIX element) as a miCOMPRESSED variable, compressed as a stream."""
    z = zlib.compressobj(9)
    body = b"".join(z.compress(c) for c in chunks) + z.flush()
    return struct.pack("<II", 15, len(body)) + body


def compressed(*elements: bytes) -> bytes:
    """Each element as its own miCOMPRESSED variable."""
    return b"".join(element(15, zlib.compress(e)) for e in elements)
