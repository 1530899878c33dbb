""".npz archives read member by member: only the member asked for is inflated, within bounds.

Opening an archive reads its central directory only. Looking up a member checks its
declared size against its compressed size (`--max-ratio`, 1000:1 by default) and then
inflates it as a stream that never hands out more than the declared size, so a member
that lies about its size is stopped after that many bytes (and fails zipfile's CRC check).
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import IO

import numpy as np

from ..errors import VprError, opening
from ..limits import MAX_RATIO, check_ratio
from .lazy import LazyArrays

MemberReader = Callable[[IO[bytes], str, int], np.ndarray]


def _shown(text: str) -> str:
    return text if text.isprintable() else repr(text)


def _problem(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return _shown(lines[0]) if lines else type(exc).__name__


class NpzArchive(LazyArrays[zipfile.ZipInfo]):
    """Member name (without `.npy`) -> array, each read on lookup by `read_member`."""

    def __init__(self, path: Path, infos: dict[str, zipfile.ZipInfo], read_member: MemberReader, max_ratio: float):
        super().__init__(path, infos, max_ratio)
        self.read_member = read_member

    def __getitem__(self, key: str) -> np.ndarray:
        info = self.entries[key]
        source = f"{self.path}[{_shown(key)}]"
        check_ratio(source, info.file_size, info.compress_size, self.max_ratio)
        try:
            with zipfile.ZipFile(self.path) as zf, zf.open(info) as member:
                return self.read_member(member, source, info.file_size)
        except VprError:
            raise
        except FileNotFoundError:
            raise VprError(f"{self.path}: no such file") from None
        except MemoryError:
            raise VprError(f"{source}: does not fit in memory") from None
        except Exception as exc:  # zipfile on hostile bytes: BadZipFile (CRC), zlib.error, NotImplementedError, ...
            raise VprError(f"{source}: not a readable .npz member ({_problem(exc)})") from None


def npz_archive(path: Path | str, read_member: MemberReader, *, max_ratio: float | None = None) -> NpzArchive:
    """The archive's members, from its central directory (nothing is inflated yet)."""
    path = Path(path)
    with opening(path, ".npz file"):
        try:
            with zipfile.ZipFile(path) as zf:
                infos = {}
                for info in zf.infolist():
                    if not info.is_dir():
                        infos[info.filename[:-4] if info.filename.endswith(".npy") else info.filename] = info
        except (FileNotFoundError, IsADirectoryError, PermissionError):
            raise  # named by `opening`
        except Exception as exc:  # zipfile on hostile bytes: BadZipFile, OverflowError, ValueError, ...
            raise VprError(f"{path}: not a readable .npz archive ({_problem(exc)})") from None
    return NpzArchive(path, infos, read_member, MAX_RATIO if max_ratio is None else max_ratio)
