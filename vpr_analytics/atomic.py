"""Writing a file the user named all at once: a temporary file beside it, then one rename.

A reader (or a browser) never sees half a report, and a writer killed at any point leaves
the previous file (or none) under the name; at worst a hidden `.<name>.<pid>.tmp` beside it,
which the next write of the same name removes once its writer is gone.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from .errors import VprError
from .faults import checkpoint


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_stale(out: Path) -> None:
    prefix = f".{out.name}."
    for tmp in out.parent.glob(f".{out.name}.*.tmp"):
        pid = tmp.name[len(prefix):-len(".tmp")]
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            tmp.unlink(missing_ok=True)


def write_atomically(out: Path, data: str | bytes) -> None:
    """Write `data` (text as UTF-8) to `out`: temporary file, fsync, rename (VprError on failure)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale(out)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            checkpoint("file.write")
            fh.write(data.encode("utf-8") if isinstance(data, str) else data)
            fh.flush()
            os.fsync(fh.fileno())
        checkpoint("file.rename")
        os.replace(tmp, out)
    except OSError as exc:
        raise VprError(f"cannot write {out}: {exc.strerror or exc}") from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink()
