"""Ingest (time and peak memory), the outcomes SQL, and HOG extraction benchmarks."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from vpr_analytics.analytics.metrics import outcomes_from_scores
from vpr_analytics.engine import Engine
from vpr_analytics.ingest.core import TechniqueMatrix, ingest
from vpr_analytics.lake import Lake

from . import lakeio
from . import ref_numpy as rn
from .data import CORRIDOR, REPO, WORK, spedtest_lake, synthetic_matrices
from .harness import Row, compare, pick, shape


def bench_ingest() -> list[Row]:
    """Ingest of one Q x R matrix (checks, Parquet, outcomes SQL, manifest) vs a bare pyarrow write."""
    q = r = pick(2000, 500)
    gt, (m,) = synthetic_matrices(q, r, 1)
    target = WORK / "ingest"
    plain = WORK / "plain.parquet"

    def ours():
        shutil.rmtree(target, ignore_errors=True)
        ingest(Lake(target), "bench", gt, [TechniqueMatrix("t0", m, "bench", "x")], source="bench")
        return lakeio.similarity(Lake(target), "bench", "t0", q, r)

    def pyarrow_write():
        table = pa.table({"query_id": np.repeat(np.arange(q, dtype=np.int32), r),
                          "ref_id": np.tile(np.arange(r, dtype=np.int32), q), "similarity": m.reshape(-1)})
        pq.write_table(table, plain, row_group_size=1 << 20)
        return plain

    def check(written: np.ndarray, path) -> None:
        back = pq.read_table(path)
        dense = np.empty((q, r), np.float32)
        dense[back.column("query_id").to_numpy(), back.column("ref_id").to_numpy()] = back.column("similarity").to_numpy()
        if not (np.array_equal(written, m) and np.array_equal(dense, m)):
            raise AssertionError("ingest and pyarrow do not both write the matrix given")

    return compare("ingest matrix", shape("synthetic", q, r, 1), lambda: ours(), {"pyarrow": pyarrow_write},
                   check=check, extra={"ours_includes": "checks, scores + score_stats Parquet, outcomes SQL, manifest"})


def bench_outcomes() -> list[Row]:
    """The outcomes SQL alone (top-1, runner-up, correct, first correct rank) from the scores."""
    lake = spedtest_lake()
    if lake is None:
        return []
    ds = "spedtest"
    q, r = lakeio.shape(lake, ds)
    techs = lakeio.techniques(lake, ds)

    def load():
        return lakeio.similarities(lake, ds, techs, q, r), lakeio.gt_matrix(lake, ds, q, r)

    mats, g = load()

    eng = Engine(lake.root)  # one session per case, as a user's (untimed: ~40 ms of views)


    def ours():
        return outcomes_from_scores(eng, ds)

    def numpy_full():
        m, gg = load()
        return {t: rn.outcomes(s, gg) for t, s in m.items()}

    def loop():
        m, gg = load()
        res = {}
        for t, s in m.items():
            top1, rank = [], []
            for i in range(q):
                order = np.argsort(-s[i], kind="stable")
                top1.append(int(order[0]))
                hits = np.flatnonzero(gg[i][order])
                rank.append(int(hits[0]) + 1 if hits.size else 0)
            res[t] = {"top1_ref_id": np.array(top1), "first_correct_rank": np.array(rank)}
        return res

    def check(frame, got) -> None:
        for t in techs:
            part = frame.filter(frame["technique"] == t).sort("query_id")
            for col in ("top1_ref_id", "first_correct_rank"):
                if not np.array_equal(part[col].fill_null(0).to_numpy(), np.asarray(got[t][col])):
                    raise AssertionError(f"outcomes {t}: column {col} differs")

    return compare("outcomes SQL (top-1, runner-up, ranks)", shape(ds, q, r, len(techs)), ours,
                   {"numpy": numpy_full, "numpy_in_memory": lambda: {t: rn.outcomes(s, g) for t, s in mats.items()},
                    "loop": loop}, check=check)


_MEMORY_SCRIPT = textwrap.dedent("""
    import json, resource, sys, tempfile
    import numpy as np
    sys.path.insert(0, {repo!r})
    from vpr_analytics.ingest.core import TechniqueMatrix, ingest
    from vpr_analytics.ingest.ground_truth import GroundTruth
    from vpr_analytics.lake import Lake
    from vpr_analytics.engine import Engine

    def rss():
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    q, r, top_k = {q}, {r}, {top_k}
    Engine(tempfile.mkdtemp()).close()  # DuckDB loaded before the baseline is taken
    before = rss()
    m = np.random.default_rng(0).random((q, r), dtype=np.float32)
    gt = GroundTruth.tolerance(q, r, 2)
    kwargs = {{"top_k": top_k}} if top_k else {{}}
    ingest(Lake(tempfile.mkdtemp(dir={work!r})), "mem", gt, [TechniqueMatrix("t0", m, "bench", "x")],
           source="bench", **kwargs)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({{"before": before, "peak": peak, "matrix": m.nbytes}}))
""")


def _peak_memory(q: int, r: int, top_k: int | None) -> dict[str, int]:
    script = _MEMORY_SCRIPT.format(repo=str(REPO), q=q, r=r, top_k=top_k, work=str(WORK))
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True, cwd=REPO)
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_ingest_memory() -> list[Row]:
    """Peak RSS of a fresh process ingesting one Q x R matrix, above its RSS before making the
    matrix (so the matrix itself counts), vs 3x the matrix's float32 size."""
    q = r = pick(6000, 1500)
    rows = []
    modes: list[int | None] = [None]
    if "top_k" in ingest.__code__.co_varnames:
        modes.append(20)
    for top_k in modes:
        got = _peak_memory(q, r, top_k)
        used = (got["peak"] - got["before"]) / 2**30
        allowed = 3 * got["matrix"] / 2**30
        rows.append(Row("ingest peak memory (GiB)", shape("synthetic", q, r, 1, top_k), used, "3x float32 matrix",
                        allowed, allowed / used if used > 0 else float("inf"),
                        {"unit": "GiB (ours_s, baseline_s columns)", "matrix_gib": got["matrix"] / 2**30,
                         "process_peak_rss_gib": got["peak"] / 2**30, "rss_before_gib": got["before"] / 2**30,
                         "measured": "ru_maxrss of a subprocess minus its VmRSS before the matrix was made"},
                        1.0, "peak <= 3x float32 size"))
    return rows


def _corridor_images(n: int) -> list[np.ndarray]:
    from vpr_analytics.extractors.base import read_image

    paths = sorted((CORRIDOR / "query").glob("*.jpg")) + sorted((CORRIDOR / "ref").glob("*.jpg"))
    return [read_image(p, colour=True) for p in paths[:n]]


def bench_hog() -> list[Row]:
    """HOG per image, both presets, vs cv2.HOGDescriptor with the same geometry on the same images.

    Preset vprbench is cv2.HOGDescriptor itself (checked equal); preset thesis is
    scikit-image's HOG (L2-Hys blocks), compared with the cv2 descriptor of the same cells,
    blocks and bins on the grey image (a different implementation: lengths checked equal, and
    the mean cosine similarity of the two descriptors is reported).
    """
    if not CORRIDOR.exists():
        return []
    import cv2

    from vpr_analytics.extractors import create

    images = _corridor_images(pick(60, 10))
    n = len(images)
    rows = []
    for preset in ("vprbench", "thesis"):
        ext = create("hog", preset=preset)
        p = ext.params
        size = (p["size"], p["size"])
        block = p["cell"] * p["block"]
        hog = cv2.HOGDescriptor(size, (block, block), (p["block_stride"], p["block_stride"]), (p["cell"], p["cell"]),
                                p["bins"])
        grey = preset == "thesis"

        def ours(ext=ext):
            return [ext.describe_image(im) for im in images]

        def opencv(hog=hog, grey=grey, size=size):
            out = []
            for im in images:
                x = cv2.cvtColor(im, cv2.COLOR_BGR2GRAY) if grey else im
                out.append(np.asarray(hog.compute(cv2.resize(x, size))).reshape(-1))
            return out

        info: dict[str, object] = {"images": n, "source": "the first Corridor query images (160 x 120)", "per_image": True}

        def check(a, b, preset=preset, info=info) -> None:
            if preset == "vprbench":
                if not all(np.array_equal(x, y) for x, y in zip(a, b, strict=True)):
                    raise AssertionError("hog vprbench differs from cv2.HOGDescriptor")
                info["equal_to_cv2"] = True
                return
            if {x.size for x in a} != {y.size for y in b}:
                raise AssertionError(f"descriptor lengths differ: {a[0].size} vs {b[0].size}")
            cos = [float(x @ y / (np.linalg.norm(x) * np.linalg.norm(y) or 1.0)) for x, y in zip(a, b, strict=True)]
            info["mean_cosine_vs_cv2"] = round(float(np.mean(cos)), 4)

        got = compare(f"HOG per image (preset {preset})", shape("corridor", 111, 111, 1, images=n), ours,
                      {"opencv": opencv}, check=check, extra=info, targets={"opencv": None})
        for row in got:
            row.ours_s /= n
            row.baseline_s /= n
            row.target_text = "(no target in issue 9)"
        rows += got
    return rows
