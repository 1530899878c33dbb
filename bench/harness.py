"""Timing contenders side by side in one process: medians of repeated runs after a warm-up."""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results.json"


@dataclass
class Row:
    benchmark: str
    data: str
    ours_s: float
    baseline: str
    baseline_s: float
    ratio: float  # baseline / ours: > 1 means we are faster
    extra: dict[str, Any] = field(default_factory=dict)


def median_seconds(fn: Callable[[], object], repeat: int = 5, warmup: int = 1) -> float:
    """Median wall time of `fn` over `repeat` runs, after `warmup` untimed runs."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def compare(benchmark: str, data: str, ours: Callable[[], object], baselines: dict[str, Callable[[], object]],
            *, repeat: int = 5, baseline_repeat: int | None = None, check: Callable[[object, object], None] | None = None,
            extra: dict[str, Any] | None = None) -> list[Row]:
    """Time `ours` and each baseline in the same run; optionally check they agree first."""
    if check is not None:
        expected = ours()
        for fn in baselines.values():
            check(expected, fn())
    ours_s = median_seconds(ours, repeat)
    rows = []
    for name, fn in baselines.items():
        slow = name == "loop" or name == "pref_voting"
        base_s = median_seconds(fn, baseline_repeat or (3 if slow else repeat), warmup=0 if slow else 1)
        rows.append(Row(benchmark, data, ours_s, name, base_s, base_s / ours_s if ours_s > 0 else float("inf"),
                        dict(extra or {})))
    return rows


def machine() -> dict[str, Any]:
    mem = 0
    try:
        with open("/proc/meminfo") as fh:
            mem = int(fh.readline().split()[1]) * 1024
    except OSError:
        pass
    return {"cores": os.cpu_count(), "ram_gib": round(mem / 2**30, 1), "python": platform.python_version(),
            "platform": platform.platform()}


def print_rows(rows: list[Row]) -> None:
    head = f"{'benchmark':34s} {'data':44s} {'ours_s':>9s} {'baseline':16s} {'baseline_s':>10s} {'ratio':>8s}"
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r.benchmark:34s} {r.data:44s} {r.ours_s:9.4f} {r.baseline:16s} {r.baseline_s:10.4f} {r.ratio:8.2f}")


def write_results(rows: list[Row], notes: list[str]) -> None:
    RESULTS.write_text(json.dumps({"machine": machine(), "rows": [asdict(r) for r in rows], "notes": notes}, indent=1))
