"""What readers' verification costs (issue 14): the SPEDTEST pipeline with and without it.

A pipeline run is every analysis of `vpr pipeline` on SPEDTEST (metrics, complementarity,
McNemar, oracle subsets, SwitchHit, SwitchFuse, voting), each as its `vpr` command in this
process, as `make report` runs them, from an empty verification cache (as a fresh process
starts): every lake file an analysis reads is hashed once and compared with the manifest.

Two figures:
- the time spent verifying (everything the engines' verifiers do, measured inside them)
  against the pipeline without verification: the target is less than 10 % (ratio >= 10);
- the pipeline with verification against the pipeline with verification switched off,
  runs interleaved (with, without, with, ...) so that load drifts hit both alike; on a
  loaded machine the difference of these medians is mostly noise, hence the first figure.
"""

from __future__ import annotations

import contextlib
import io
import statistics
import time
from collections.abc import Iterator

from vpr_analytics import verify
from vpr_analytics.lake import Lake
from vpr_analytics.pipeline import run_analyses

from . import lakeio
from .data import spedtest_lake
from .harness import QUICK, REPEAT, Row, median_seconds, shape


@contextlib.contextmanager
def _verification(on: bool, spent: list[float]) -> Iterator[None]:
    """Verification on (timed: its seconds are appended to `spent`) or off."""
    tables, named_in, everything = verify.Verifier.tables, verify.Verifier.named_in, verify.Verifier.everything
    depth = [0]

    def timed(fn):
        def run(self, *args):
            depth[0] += 1
            start = time.perf_counter()
            try:
                return fn(self, *args)
            finally:
                depth[0] -= 1
                if depth[0] == 0:  # the outermost call only: named_in calls tables
                    spent.append(time.perf_counter() - start)
        return run

    if on:
        verify.Verifier.tables = timed(tables)  # type: ignore[method-assign]
        verify.Verifier.named_in = timed(named_in)  # type: ignore[method-assign]
        verify.Verifier.everything = timed(everything)  # type: ignore[method-assign]
    else:
        verify.Verifier.tables = lambda self, names: None  # type: ignore[method-assign]
    try:
        yield
    finally:
        verify.Verifier.tables, verify.Verifier.named_in, verify.Verifier.everything = tables, named_in, everything


def _pipeline(lake: Lake, *, verified: bool) -> tuple[float, float]:
    """(seconds of one pipeline run, seconds of it spent verifying)."""
    verify._VERIFIED.clear()  # as in a fresh process: every file is hashed again
    spent: list[float] = []
    with _verification(verified, spent), contextlib.redirect_stderr(io.StringIO()):
        start = time.perf_counter()
        run_analyses(lake.root, "spedtest")
        total = time.perf_counter() - start
    return total, sum(spent)


def bench_verification() -> list[Row]:
    lake = spedtest_lake()
    if lake is None:
        return []
    q, r = lakeio.shape(lake, "spedtest")
    data = shape("spedtest", q, r, len(lakeio.techniques(lake, "spedtest")))
    if not QUICK:  # warm-up: OS cache, imports, first compilations
        _pipeline(lake, verified=True)
        _pipeline(lake, verified=False)
    with_v, without_v, spent = [], [], []
    for _ in range(1 if QUICK else REPEAT):
        total, inside = _pipeline(lake, verified=True)
        with_v.append(total)
        spent.append(inside)
        without_v.append(_pipeline(lake, verified=False)[0])
    ours, base, verifying = (statistics.median(x) for x in (with_v, without_v, spent))
    manifest = lake.manifest()
    n_bytes = sum(int(m.get("bytes", (lake.root / f).stat().st_size)) for f, m in manifest.files.items())
    hashed = median_seconds(lambda: [verify.file_sha256(lake.root / rel) for rel in manifest.files])
    info = {"runs": len(with_v), "interleaved": True, "lake_files": len(manifest.files),
            "lake_mb": round(n_bytes / 1e6, 1), "sha256_all_files_s": round(hashed, 4),
            "verification_pct_of_pipeline": round(100 * verifying / base, 2)}
    return [
        Row("SPEDTEST pipeline: time spent verifying", data, verifying, "pipeline without verification", base,
            base / verifying if verifying else float("inf"), info, 10.0, "ratio >= 10 (verification < 10 %)"),
        Row("SPEDTEST pipeline, readers verify hashes", data, ours, "no verification", base, base / ours,
            {**info, "difference_s": round(ours - base, 3)}),
    ]
