"""Timing contenders side by side in one process: medians of repeated runs after a warm-up (SPEC 10).

`VPR_BENCH_QUICK=1` runs every contender once (no warm-up) on small data: a smoke test of
the suite, whose figures mean nothing.
"""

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
QUICK = os.environ.get("VPR_BENCH_QUICK", "") not in ("", "0")
REPEAT = 1 if QUICK else 5  # SPEC 10: medians of at least 5 runs after a warm-up
SLOW_REPEAT = 1 if QUICK else 3  # per-query loop and pref_voting baselines that take seconds
SLOW_BASELINES = ("loop", "pref_voting")

# issue 9 item 3: the minimum ratio (baseline / ours) of each kind of row
TARGETS = {"loop": 20.0, "numpy": 0.5, "pref_voting": 100.0, "pyarrow": 0.5}


def pick(full: Any, quick: Any) -> Any:
    """`quick` under VPR_BENCH_QUICK, else `full`."""
    return quick if QUICK else full


def shape(name: str, q: int, r: int, techniques: int, k: int | None = None, **more: Any) -> str:
    """The data column: dataset, Q, R, techniques, K (refs stored per query; K = R is full storage)."""
    extra = "".join(f" {key}={value}" for key, value in more.items())
    return f"{name} Q={q} R={r} T={techniques} K={r if k is None else k}{extra}"


@dataclass
class Row:
    benchmark: str
    data: str
    ours_s: float
    baseline: str
    baseline_s: float
    ratio: float  # baseline / ours: > 1 means we are faster
    extra: dict[str, Any] = field(default_factory=dict)
    target: float | None = None  # minimum ratio for the target to be met (None: no target)
    target_text: str = ""

    @property
    def met(self) -> bool | None:
        if self.target is None or self.ratio != self.ratio:  # no target, or NaN
            return None
        return self.ratio >= self.target


def median_seconds(fn: Callable[[], object], repeat: int = REPEAT, warmup: int = 1) -> float:
    """Median wall time of `fn` over `repeat` runs, after `warmup` untimed runs."""
    for _ in range(0 if QUICK else warmup):
        fn()
    times = []
    for _ in range(1 if QUICK else max(1, repeat)):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def default_target(baseline: str) -> tuple[float | None, str]:
    t = TARGETS.get(baseline)
    if t is None:
        return None, "(floor, no target)" if baseline == "numpy_in_memory" else ""
    if baseline == "numpy":
        return t, "ratio >= 0.5 (<= 2x slower than numpy)"
    if baseline == "pyarrow":
        return t, "ratio >= 0.5 (>= half pyarrow's throughput)"
    return t, f"ratio >= {t:g}"


def compare(benchmark: str, data: str, ours: Callable[[], object], baselines: dict[str, Callable[[], object]],
            *, repeat: int = REPEAT, slow_repeat: int = SLOW_REPEAT,
            check: Callable[[object, object], None] | dict[str, Callable[[object, object], None]] | None = None,
            extra: dict[str, Any] | None = None, per_query: dict[str, float] | None = None,
            targets: dict[str, float | None] | None = None) -> list[Row]:
    """Time `ours` and each baseline in the same run; first check every baseline agrees with ours.

    `check(ours_result, baseline_result)` raises when they differ (a dict gives one per
    baseline; a baseline without one is not checked). The loop and pref_voting baselines
    run `slow_repeat` times with no warm-up beyond the check run. `per_query` scales a
    baseline's time by a factor (ours over the whole dataset vs a baseline on a sample of
    queries: factor = queries of ours / queries of the baseline).
    """
    checked: dict[str, bool] = {}
    if check is not None:
        expected = ours()
        for name, fn in baselines.items():
            fn_check = check.get(name) if isinstance(check, dict) else check
            if fn_check is not None:
                fn_check(expected, fn())
                checked[name] = True
    ours_s = median_seconds(ours, repeat)
    rows = []
    for name, fn in baselines.items():
        slow = name in SLOW_BASELINES
        base_s = median_seconds(fn, slow_repeat if slow else repeat, warmup=0 if slow else 1)
        factor = (per_query or {}).get(name, 1.0)
        info = dict(extra or {})
        info["runs"] = slow_repeat if slow else repeat
        info["checked_equal"] = checked.get(name, False)
        if factor != 1.0:
            info["baseline_sample_s"] = base_s
            info["scaled_to_all_queries_by"] = factor
            base_s *= factor
        target, text = default_target(name)
        if targets and name in targets:
            target = targets[name]
            text = f"ratio >= {target:g}" if target is not None else ""
        rows.append(Row(benchmark, data, ours_s, name, base_s, base_s / ours_s if ours_s > 0 else float("inf"),
                        info, target, text))
    return rows


def machine() -> dict[str, Any]:
    mem = 0
    try:
        with open("/proc/meminfo") as fh:
            mem = int(fh.readline().split()[1]) * 1024
    except OSError:
        pass
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {"cores": os.cpu_count(), "ram_gib": round(mem / 2**30, 1), "python": platform.python_version(),
            "platform": platform.platform(), "load_avg_1_5_15": [round(x, 2) for x in load], "quick": QUICK}


def verdict(row: Row) -> str:
    met = row.met
    return "-" if met is None else ("met" if met else "MISSED")


def print_rows(rows: list[Row]) -> None:
    head = (f"{'benchmark':36s} {'data':40s} {'ours_s':>9s} {'baseline':16s} {'baseline_s':>10s} {'ratio':>9s}  "
            f"target")
    print(head)
    print("-" * (len(head) + 30))
    for r in rows:
        print(f"{r.benchmark:36s} {r.data:40s} {r.ours_s:9.4f} {r.baseline:16s} {r.baseline_s:10.4f} {r.ratio:9.2f}  "
              f"{verdict(r)} {r.target_text}".rstrip())


def write_results(rows: list[Row], notes: list[str], seconds: float) -> None:
    payload = {"machine": machine(), "total_seconds": round(seconds, 1),
               "rows": [{**asdict(r), "met": r.met} for r in rows], "notes": notes}
    RESULTS.write_text(json.dumps(payload, indent=1, default=str))
