"""Bounds on what a hostile file can make the toolkit allocate, decompress or write.

One place for the defaults (`--max-ratio`, `--max-pixels`, `--max-bytes`), the size
parser behind them, and the reader that counts the bytes a stream really produces.
"""

from __future__ import annotations

import re
from typing import IO

from .errors import VprError

MAX_RATIO = 1000.0  # decompressed : compressed bytes of one archive member or stream (--max-ratio)
MAX_PIXELS = 50_000_000  # width x height of one image (--max-pixels)
DEFAULT_MAX_BYTES = 32 << 30  # what `vpr fetch` unpacks when the registry declares no size (--max-bytes)

_UNITS = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}
_SIZE = re.compile(r"\s*(\d+(?:\.\d+)?)\s*([KMGT]?)(?:I?B)?\s*", re.IGNORECASE)


def parse_bytes(text: str, what: str = "--max-bytes") -> int:
    """`1000`, `500M`, `20G`, `1.5GiB` -> bytes (K, M, G, T are powers of 1024)."""
    match = _SIZE.fullmatch(str(text))
    if not match:
        raise VprError(f"{what}: {text!r} is not a size (e.g. 800M, 20G or a number of bytes)")
    value = int(float(match.group(1)) * _UNITS[match.group(2).upper()])
    if value < 1:
        raise VprError(f"{what}: {text!r} must be at least 1 byte")
    return value


def shown_bytes(n: int) -> str:
    """`1073741824` -> `1073741824 bytes (1.0 GiB)`: exact, and readable."""
    for unit, size in (("TiB", 1 << 40), ("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= size:
            return f"{n} bytes ({n / size:.1f} {unit})"
    return f"{n} bytes"


def check_ratio(source: str, declared: int, compressed: int, max_ratio: float) -> None:
    """Refuse a member whose declared size is more than `max_ratio` times its compressed size."""
    if max_ratio > 0 and declared > max_ratio * max(compressed, 1):
        raise VprError(f"{source}: declares {shown_bytes(declared)} from {compressed} compressed bytes, a ratio of "
                       f"{declared / max(compressed, 1):.0f}:1 above --max-ratio {max_ratio:g} (a decompression bomb?)")


class CountingReader:
    """A binary stream that hands out at most `limit` bytes and counts what it handed out.

    A read never asks the underlying stream for more than is left (past the limit it
    reads as the end of the stream), so a decompressor behind it never produces more than
    `limit` bytes, whatever its headers declared.
    """

    def __init__(self, raw: IO[bytes], limit: int, what: str):
        self.raw, self.limit, self.what = raw, limit, what
        self.count = 0

    def _allowed(self, n: int | None) -> int:
        left = self.limit - self.count
        return left if n is None or n < 0 or n > left else n

    def read(self, n: int | None = -1) -> bytes:
        want = self._allowed(n)
        data = self.raw.read(want) if want > 0 else b""
        self.count += len(data)
        return data

    def readline(self, n: int | None = -1) -> bytes:
        want = self._allowed(n)
        data = self.raw.readline(want) if want > 0 else b""
        self.count += len(data)
        return data

    def readinto(self, buffer: bytearray | memoryview) -> int:
        view = memoryview(buffer).cast("B")
        data = self.read(len(view))
        view[:len(data)] = data
        return len(data)

    def tell(self) -> int:
        return self.count

    @property
    def left(self) -> int:
        return self.limit - self.count
