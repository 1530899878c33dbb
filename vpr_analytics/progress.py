"""Progress of long steps (extraction, matching, large ingests) on stderr.

On a terminal: a tqdm bar, as before. Otherwise (piped, a log file, CI): one plain line at
least every `interval` seconds while the step runs, from a background ticker, so a slow
step is never silent, and one closing line for a step that printed any; a step shorter than
the interval prints nothing. The interval is 10 s, or `$VPR_PROGRESS_INTERVAL` seconds.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from types import TracebackType
from typing import IO, Any

from .errors import VprError

INTERVAL_ENV = "VPR_PROGRESS_INTERVAL"
DEFAULT_INTERVAL = 10.0


def interval_from_env() -> float:
    raw = os.environ.get(INTERVAL_ENV, "").strip()
    if not raw:
        return DEFAULT_INTERVAL
    try:
        value = float(raw)
    except ValueError:
        value = float("nan")
    if not value > 0 or value == float("inf"):
        raise VprError(f"${INTERVAL_ENV}: expected a number of seconds > 0, got {raw!r}")
    return value


def is_terminal(stream: IO[str]) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


class Progress:
    """Counts `done` of `total` (None: a step with no count, e.g. one matching call) for `label`."""

    def __init__(self, total: int | None, label: str, *, unit: str = "img", enabled: bool = True,
                 interval: float | None = None, stream: IO[str] | None = None) -> None:
        self.total, self.label, self.unit = total, label, unit
        self.done = 0
        self.lines = 0  # plain lines printed (not counting the tqdm bar)
        self.stream = stream if stream is not None else sys.stderr
        self._start = time.monotonic()
        self._bar: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        if not enabled:
            return
        if is_terminal(self.stream):
            from tqdm import tqdm

            self._bar = tqdm(total=total, desc=label, unit=unit, file=self.stream, leave=False, dynamic_ncols=True)
            return
        self._interval = interval if interval is not None else interval_from_env()
        self._thread = threading.Thread(target=self._tick, name=f"progress: {label}", daemon=True)
        self._thread.start()

    def _tick(self) -> None:
        while not self._stop.wait(self._interval):
            self._line()

    def text(self, *, final: bool = False, ok: bool = True) -> str:
        elapsed = time.monotonic() - self._start
        if final:
            count = f"{self.done} {self.unit} " if self.total is not None else ""
            return f"{self.label}: {'done' if ok else 'stopped'}, {count}in {elapsed:.1f} s"
        if self.total is None:
            return f"{self.label}: running, {elapsed:.0f} s so far"
        share = self.done / self.total if self.total else 1.0
        left = f", about {elapsed * (1 - share) / share:.0f} s left" if 0 < share < 1 else ""
        return f"{self.label}: {self.done}/{self.total} {self.unit} ({100 * share:.0f} %), {elapsed:.0f} s{left}"

    def _line(self, *, final: bool = False, ok: bool = True) -> None:
        with self._lock:
            print(self.text(final=final, ok=ok), file=self.stream, flush=True)
            self.lines += 1

    def update(self, n: int = 1) -> None:
        with self._lock:
            self.done += n
        if self._bar is not None:
            self._bar.update(n)

    def close(self, *, ok: bool = True) -> None:
        """Stop the ticker; a step that printed a line ends with one more ("done" or, `ok` false, "stopped")."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
            if self.lines:
                self._line(final=True, ok=ok)
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close(ok=exc_type is None)
