"""The one exception type the CLI turns into a one-line `Error: ...` and exit status 1."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path


class VprError(Exception):
    """A problem with the user's input or the lake, stated so the user can act on it."""


def one_line(text: str) -> str:
    """`text` with every control character escaped (a newline as \\n): messages quote file and
    folder names, which may hold any character, and an error must stay one line."""
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)


@contextlib.contextmanager
def opening(path: Path | str, kind: str) -> Iterator[None]:
    """Turn the OS's errors on opening `path` into VprErrors naming it (`kind`: ".npy file", ...)."""
    try:
        yield
    except FileNotFoundError:
        raise VprError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise VprError(f"{path}: is a folder, not a {kind}") from None
    except PermissionError:
        raise VprError(f"{path}: permission denied") from None
