"""Scaling in top-K storage: Q = 1k .. 16k queries at R = 16k refs, 8 techniques, K = 20.

The ingest API takes dense Q x R matrices and, in top-K mode, still stages the full matrix
to compute exact outcomes: at 16k x 16k x 8 that is 2G score rows (8 GiB of float32 and
tens of GB of scratch Parquet), far beyond the 15-minute budget of `make bench`. So the
top-K lake is generated directly, table by table, with the lake's own transaction: each
query's K stored refs and similarities, `score_stats`, and the outcomes of the implied full
matrix (every ref left out scores below the K-th kept one; a GT ref left out is given a rank
beyond K). The statistics timed read that lake exactly as they read an ingested one.
"""

from __future__ import annotations

import json
import math
import warnings
from datetime import UTC, datetime

import numpy as np
import pyarrow as pa

from vpr_analytics.analytics.complementarity import pair_table
from vpr_analytics.analytics.metrics import technique_metrics
from vpr_analytics.analytics.voting import VoteConfig, vote_decisions
from vpr_analytics.engine import Engine
from vpr_analytics.ingest.ground_truth import GroundTruth
from vpr_analytics.lake import Lake
from vpr_analytics.schema import all_schemas

from .data import WORK
from .harness import Row, median_seconds, pick, shape

TOLERANCE = 2


def top_k_tables(q: int, r: int, k: int, hit_rate: float, seed: int) -> dict[str, dict[str, np.ndarray]]:
    """One technique's top-K `scores`, `score_stats` and `outcomes` columns, query ids 0..q-1."""
    rng = np.random.default_rng(seed)
    qs = np.arange(q)
    # K distinct refs near the query's own frame: cumulative gaps from the frame (gap 0 = the frame)
    gaps = rng.integers(1, max(2, r // (4 * k)), size=(q, k))
    gaps[:, 0] = np.where(rng.random(q) < hit_rate, 0, rng.integers(TOLERANCE + 1, 4 * TOLERANCE + 1, size=q))
    refs = (qs[:, None] + np.cumsum(gaps, axis=1)) % r
    refs = np.take_along_axis(refs, np.argsort(rng.random((q, k)), axis=1), axis=1)  # any rank order
    sims = (1.0 - np.cumsum(rng.uniform(1e-3, 2e-2, size=(q, k)), axis=1)).astype(np.float32)  # strictly desc
    in_gt = np.abs(refs - qs[:, None]) <= TOLERANCE
    first = np.where(in_gt.any(axis=1), np.argmax(in_gt, axis=1) + 1, k + 1 + qs % 50)
    scores = {"query_id": np.repeat(qs, k).astype(np.int32), "ref_id": refs.reshape(-1).astype(np.int32),
              "similarity": sims.reshape(-1)}
    stats = {"query_id": qs.astype(np.int32), "n_refs": np.full(q, r, np.int32), "n_stored": np.full(q, k, np.int32),
             "min_similarity": np.zeros(q, np.float32), "max_similarity": sims[:, 0], "kth_similarity": sims[:, -1]}
    outcomes = {"query_id": qs.astype(np.int32), "top1_ref_id": refs[:, 0].astype(np.int32),
                "top1_score": sims[:, 0], "top2_score": sims[:, 1], "correct": in_gt[:, 0],
                "first_correct_rank": first.astype(np.int32)}
    return {"scores": scores, "score_stats": stats, "outcomes": outcomes}


def top_k_lake(lake: Lake, dataset: str, q: int, r: int, n_tech: int, k: int) -> None:
    """Write a top-K dataset straight into `lake` (one transaction)."""
    gt = GroundTruth.tolerance(q, r, TOLERANCE)
    techs = [f"t{i}" for i in range(n_tech)]
    tech_cols = {c.name for c in all_schemas()["techniques"].columns}
    with lake.transaction() as tx:
        tx.write("datasets", pa.Table.from_pylist([{
            "dataset": dataset, "n_queries": q, "n_refs": r, "source": "bench top-K generator",
            "gt_kind": gt.kind, "ingested_at": datetime.now(UTC)}]), origin="bench")
        tx.write("ground_truth", gt.to_arrow(dataset), origin="bench")
        rows = [{"dataset": dataset, "technique": t, "source": "bench", "descriptor": "synthetic top-K",
                 "encode_seconds": None, "match_seconds": None, "params": json.dumps({}), "top_k": k} for t in techs]
        tx.write("techniques", pa.Table.from_pylist([{c: v for c, v in row.items() if c in tech_cols} for row in rows]),
                 origin="bench")
        for i, t in enumerate(techs):
            tables = top_k_tables(q, r, k, 0.3 + 0.05 * i, seed=i)
            part = {"dataset": dataset, "technique": t}
            tx.write("scores", pa.table(tables["scores"]), origin="bench", partition=part)
            tx.write("score_stats", pa.table(tables["score_stats"]), origin="bench", partition=part)
            tx.write("outcomes", pa.table({"dataset": [dataset] * q, "technique": [t] * q, **tables["outcomes"]}),
                     origin="bench")


def _slope(qs: list[int], times: list[float]) -> float:
    return float(np.polyfit(np.log(qs), np.log(times), 1)[0])


def bench_scaling() -> list[Row]:
    r = pick(16000, 4000)
    qs = pick([1000, 2000, 4000, 8000, 16000], [250, 500, 1000])
    n_tech, k = 8, 20
    lake = Lake(WORK / "scaling")
    for q in qs:
        top_k_lake(lake, f"q{q}", q, r, n_tech, k)
    stats = {
        "technique metrics": lambda eng, ds: technique_metrics(eng, ds),
        "complementarity all pairs": lambda eng, ds: pair_table(eng, ds),
        "vote borda": lambda eng, ds: vote_decisions(eng, ds, [f"t{i}" for i in range(n_tech)], ["borda"],
                                                     VoteConfig(top_k=10)),
    }
    rows: list[Row] = []
    for name, fn in stats.items():
        times = []
        eng = Engine(lake.root)  # one session, as in the other cases
        for q in qs:
            def run(q=q, fn=fn, eng=eng):
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # top-K bound notes (the timed result is the same)
                    return fn(eng, f"q{q}")
            times.append(median_seconds(run))
        eng.close()
        slope = _slope(qs, times)
        tail = math.log(times[-1] / times[-2]) / math.log(qs[-1] / qs[-2])
        for q, t in zip(qs, times, strict=True):
            linear = times[0] * q / qs[0]
            rows.append(Row(f"scaling {name}", shape("synthetic top-K", q, r, n_tech, k), t, f"linear from Q={qs[0]}",
                            linear, linear / t, {"note": "baseline = time at the smallest Q scaled linearly"}))
        rows.append(Row(f"scaling slope {name}", f"Q={qs[0]}..{qs[-1]} R={r} T={n_tech} K={k}", slope, "slope 1.15",
                        1.15, 1.15 / slope if slope > 0 else float("inf"),
                        {"log_log_slope": round(slope, 3), f"slope_{qs[-2]}_{qs[-1]}": round(tail, 3),
                         "times_s": [round(t, 4) for t in times], "unit": "ours_s = fitted log-log slope"},
                        1.0, "log-log slope <= 1.15"))
    return rows
