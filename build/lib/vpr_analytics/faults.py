"""Named crash points for the fault-injection tests.

`checkpoint("lake.move")` does nothing unless the environment variable VPR_KILL_AT is
`<name>:<n>`, in which case the process kills itself with SIGKILL the n-th time (1-based)
it reaches that checkpoint. The crash-safety tests use it to stop a writer at exact places
(mid-write, between moves, just before and after the manifest switch).
"""

from __future__ import annotations

import os
import signal

_ENV = "VPR_KILL_AT"
_hits: dict[str, int] = {}


def checkpoint(name: str) -> None:
    target = os.environ.get(_ENV)
    if not target:
        return
    want, _, count = target.rpartition(":")
    if want != name:
        return
    _hits[name] = _hits.get(name, 0) + 1
    if _hits[name] == int(count or 1):
        os.kill(os.getpid(), signal.SIGKILL)
