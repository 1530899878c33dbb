"""Named crash points for the fault-injection tests.

`checkpoint("lake.move")` does nothing unless the environment variable VPR_KILL_AT is
`<name>:<n>`, in which case the process kills itself with SIGKILL the n-th time (1-based)
it reaches that checkpoint. The crash-safety tests use it to stop a writer at exact places
(mid-write, between moves, just before and after the manifest switch, between a repair's
deletions, before a report's rename). With VPR_FAULT_TRACE=<file>, every checkpoint reached
is appended to that file, one name a line, so a test can list a command's kill points.
"""

from __future__ import annotations

import os
import signal

_ENV = "VPR_KILL_AT"
_TRACE = "VPR_FAULT_TRACE"
_hits: dict[str, int] = {}


def checkpoint(name: str) -> None:
    trace = os.environ.get(_TRACE)
    if trace:
        with open(trace, "a") as fh:
            fh.write(name + "\n")
    target = os.environ.get(_ENV)
    if not target:
        return
    want, _, count = target.rpartition(":")
    if want != name:
        return
    _hits[name] = _hits.get(name, 0) + 1
    if _hits[name] == int(count or 1):
        os.kill(os.getpid(), signal.SIGKILL)
