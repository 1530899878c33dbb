"""Ingest and outcomes + metrics benchmarks."""

from __future__ import annotations

import shutil

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from vpr_analytics.engine import Engine
from vpr_analytics.ingest.core import TechniqueMatrix, ingest, scores_table

from .data import WORK, spedtest_lake, synthetic_matrices
from .harness import Row, compare


def bench_ingest() -> list[Row]:
    """Ingest of one Q x R matrix (checks, Parquet, outcomes SQL, manifest) vs a bare pyarrow write."""
    q = r = 2000
    gt, (m,) = synthetic_matrices(q, r, 1)
    target = WORK / "ingest"

    def ours():
        shutil.rmtree(target, ignore_errors=True)
        from vpr_analytics.lake import Lake

        ingest(Lake(target), "bench", gt, [TechniqueMatrix("t0", m, "bench", "x")], source="bench")

    def pyarrow_write():
        table = pa.table({"query_id": np.repeat(np.arange(q, dtype=np.int32), r),
                          "ref_id": np.tile(np.arange(r, dtype=np.int32), q), "similarity": m.reshape(-1)})
        pq.write_table(table, WORK / "plain.parquet", row_group_size=1 << 20)

    def pyarrow_ours_table():  # the same table our ingest builds, written bare
        pq.write_table(scores_table(m), WORK / "plain2.parquet", row_group_size=1 << 20)

    del pyarrow_ours_table
    return compare("ingest matrix", f"synthetic Q={q} R={r} T=1", ours, {"pyarrow": pyarrow_write})


def _numpy_outcomes(scores: dict[str, np.ndarray], gt: np.ndarray) -> dict[str, np.ndarray]:
    out = {}
    for t, s in scores.items():
        top1 = np.argmax(s, axis=1)  # first maximum = lowest ref id
        out[t] = gt[np.arange(s.shape[0]), top1]
    return out


def bench_outcomes() -> list[Row]:
    lake = spedtest_lake()
    if lake is None:
        return []
    eng = Engine(lake.root)
    meta = eng.query("SELECT n_queries, n_refs FROM datasets WHERE dataset = 'spedtest'").row(0)
    q, r = meta
    techs = lake.partition_values("scores", "technique", dataset="spedtest")
    files = {t: [lake.root / f for f in lake.manifest().table_files("scores") if f"/technique={t}/" in f] for t in techs}
    gt_pairs = eng.query("SELECT query_id, ref_id FROM ground_truth WHERE dataset = 'spedtest'")

    def load():
        mats = {}
        for t, fs in files.items():
            tab = pa.concat_tables([pq.read_table(f, columns=["query_id", "ref_id", "similarity"]) for f in fs])
            s = np.empty((q, r), np.float32)
            s[tab.column("query_id").to_numpy(), tab.column("ref_id").to_numpy()] = tab.column("similarity").to_numpy()
            mats[t] = s
        g = np.zeros((q, r), bool)
        g[gt_pairs["query_id"].to_numpy(), gt_pairs["ref_id"].to_numpy()] = True
        return mats, g

    mats, g = load()

    def ours():
        return Engine(lake.root).arrow("outcomes/outcomes", dataset="spedtest")

    def numpy_full():
        m, gg = load()
        return _numpy_outcomes(m, gg)

    def numpy_in_memory():
        return _numpy_outcomes(mats, g)

    def loop():
        m, gg = load()
        res = {}
        for t, s in m.items():
            res[t] = [bool(gg[i, int(np.argmax(s[i]))]) for i in range(q)]
        return res

    data = f"spedtest Q={q} R={r} T={len(techs)}"
    return compare("outcomes (top-1, correct, ranks)", data, ours,
                   {"numpy": numpy_full, "numpy_in_memory": numpy_in_memory, "loop": loop})
