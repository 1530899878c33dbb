"""`python -m bench`: run every benchmark, print the table, write bench/results.json."""

from __future__ import annotations

import sys
import traceback

from . import cases_core
from .data import cleanup
from .harness import machine, print_rows, write_results

CASES = [cases_core.bench_ingest, cases_core.bench_outcomes]


def main() -> int:
    rows, notes = [], []
    m = machine()
    print(f"machine: {m['cores']} cores, {m['ram_gib']} GiB RAM, Python {m['python']}")
    try:
        for case in CASES:
            try:
                got = case()
                if not got:
                    notes.append(f"{case.__name__}: skipped (data not available)")
                rows += got
            except Exception as exc:  # one broken case must not hide the others' figures
                notes.append(f"{case.__name__}: failed: {type(exc).__name__}: {exc}")
                traceback.print_exc()
    finally:
        cleanup()
    print_rows(rows)
    for n in notes:
        print("note:", n)
    write_results(rows, notes)
    return 0 if not any("failed" in n for n in notes) else 1


if __name__ == "__main__":
    sys.exit(main())
