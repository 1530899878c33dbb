"""Files of named arrays read lazily: the names are listed when the file is opened, an array is
read only when it is looked up (so a bomb nobody asks for is never inflated)."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Generic, TypeVar

import numpy as np

E = TypeVar("E")


class LazyArrays(Mapping[str, np.ndarray], Generic[E]):
    """Name -> array of the file at `path`; `entries` says where each lies, `__getitem__` reads it."""

    def __init__(self, path: Path, entries: dict[str, E], max_ratio: float):
        self.path, self.entries, self.max_ratio = path, entries, max_ratio

    def __iter__(self) -> Iterator[str]:
        return iter(self.entries)

    def __len__(self) -> int:
        return len(self.entries)

    def __contains__(self, key: object) -> bool:  # Mapping's default would read the array
        return key in self.entries

    def __getitem__(self, key: str) -> np.ndarray:
        raise NotImplementedError
