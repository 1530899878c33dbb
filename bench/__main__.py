"""`python -m bench`: run every benchmark, print the table and the targets, write bench/results.json.

`python -m bench NAME ...` runs only the cases whose function name contains one of the
NAMEs (e.g. `python -m bench voting hog`). `VPR_BENCH_QUICK=1` runs each contender once on
small data (a smoke test).
"""

from __future__ import annotations

import importlib.util
import sys
import time
import traceback

from . import (
    cases_analytics,
    cases_cli,
    cases_core,
    cases_lake,
    cases_recommend,
    cases_scale,
    cases_sequence,
    cases_voting,
)
from .data import cleanup
from .harness import QUICK, machine, print_rows, verdict, write_results

CASES = [
    cases_cli.bench_cli_startup,
    cases_core.bench_ingest,
    cases_core.bench_ingest_memory,
    cases_core.bench_outcomes,
    cases_analytics.bench_metrics_spedtest,
    cases_analytics.bench_metrics_nordland,
    cases_analytics.bench_complementarity,
    cases_analytics.bench_switchhit,
    cases_analytics.bench_switchfuse,
    cases_voting.bench_voting,
    cases_sequence.bench_seqmatch_nordland,
    cases_recommend.bench_recommend,
    cases_lake.bench_verification,
    cases_core.bench_hog,
    cases_scale.bench_scaling,
]
if importlib.util.find_spec("bench.cases_spark") is not None:  # the Spark engine's cases, when present
    from . import cases_spark

    CASES.append(cases_spark.bench_spark)


def main(argv: list[str]) -> int:
    started = time.perf_counter()
    rows, notes = [], []
    m = machine()
    print(f"machine: {m['cores']} cores, {m['ram_gib']} GiB RAM, Python {m['python']}, "
          f"load {m['load_avg_1_5_15']}{' (QUICK mode: single runs, small data)' if QUICK else ''}", flush=True)
    cases = [c for c in CASES if not argv or any(a in c.__name__ for a in argv)]
    try:
        for case in cases:
            t0 = time.perf_counter()
            try:
                got = case()
                if not got:
                    notes.append(f"{case.__name__}: skipped (data not available)")
                rows += got
            except Exception as exc:  # one broken case must not hide the others' figures
                notes.append(f"{case.__name__}: failed: {type(exc).__name__}: {exc}")
                traceback.print_exc()
            print(f"  {case.__name__}: {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    finally:
        cleanup()
    print_rows(rows)
    targeted = [r for r in rows if r.met is not None]
    met = sum(1 for r in targeted if r.met)
    print(f"\ntargets: {met} of {len(targeted)} met; missed: "
          + (", ".join(f"{r.benchmark} vs {r.baseline} ({r.ratio:.2f})" for r in targeted if verdict(r) == "MISSED")
             or "none"))
    for n in notes:
        print("note:", n)
    total = time.perf_counter() - started
    print(f"total {total:.0f} s; results in bench/results.json")
    write_results(rows, notes, total)
    return 0 if not any("failed" in n for n in notes) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
