"""Analytics benchmarks: outcomes + metrics, complementarity, SwitchHit, SwitchFuse (issue 9).

Every contender starts from the lake on disk (SPEC 10): ours runs the library on an Engine
over the lake; `numpy` and `loop` read the Parquet columns they need with pyarrow first;
`numpy_in_memory` is the numpy kernel alone on arrays already in memory.
"""

from __future__ import annotations

import math
import resource

import numpy as np
import polars as pl

from vpr_analytics.analytics.complementarity import pair_table
from vpr_analytics.analytics.metrics import technique_metrics
from vpr_analytics.analytics.switchfuse import switchfuse
from vpr_analytics.analytics.switchhit import SwitchHitConfig
from vpr_analytics.analytics.switchhit_report import combination_runs, switchhit_combinations
from vpr_analytics.analytics.units import load_units, resolve_units, union_techniques
from vpr_analytics.engine import Engine
from vpr_analytics.lake import Lake

from . import lakeio, loops
from . import ref_numpy as rn
from .data import nordland_lake, spedtest_lake
from .harness import Row, compare, pick, shape

METRIC_COLUMNS = ["n_queries", "accuracy", "r_at_5", "r_at_10", "r_at_20", "auc_pr", "pr0", "rp100", "ep", "f1_max",
                  "map"]


def _close(a: float, b: float, what: str) -> None:
    if not (math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12) or (math.isnan(a) and math.isnan(b))):
        raise AssertionError(f"{what}: ours {a!r} != baseline {b!r}")


# ---------------------------------------------------------------- outcomes + metrics


def _metrics_case(lake: Lake, dataset: str, how: str) -> list[Row]:
    q, r = lakeio.shape(lake, dataset)
    techs = lakeio.techniques(lake, dataset)
    gq, gr = lakeio.gt_pairs(lake, dataset)

    eng = Engine(lake.root)  # one session per case, as a user's (untimed: ~40 ms of views)


    def ours():  # the outcomes recomputed from the scores (as numpy's twin does), then the metrics
        return technique_metrics(eng, dataset, from_scores=True)

    def numpy_kernel(mats, g, gq, gr):
        return {t: rn.technique_metrics(rn.outcomes(s, g), s, gq, gr) for t, s in mats.items()}

    def numpy_full():
        mats = lakeio.similarities(lake, dataset, techs, q, r)
        gq, gr = lakeio.gt_pairs(lake, dataset)
        g = np.zeros((q, r), bool)
        g[gq, gr] = True
        return numpy_kernel(mats, g, gq, gr)

    mats = lakeio.similarities(lake, dataset, techs, q, r)
    g = np.zeros((q, r), bool)
    g[gq, gr] = True

    def loop():
        m = lakeio.similarities(lake, dataset, techs, q, r)
        gt = lakeio.gt_lists(lake, dataset, q)
        return {t: loops.technique_metrics(s, gt) for t, s in m.items()}

    def check(frame: pl.DataFrame, got: dict[str, dict[str, float]]) -> None:
        for row in frame.iter_rows(named=True):
            for col in METRIC_COLUMNS:
                _close(float(row[col]), float(got[row["technique"]][col]), f"{row['technique']} {col}")

    peak_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    rows = compare("outcomes + metrics", shape(dataset, q, r, len(techs)), ours,
                   {"numpy": numpy_full, "numpy_in_memory": lambda: numpy_kernel(mats, g, gq, gr), "loop": loop},
                   check=check, extra={"lake": how})
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    for row in rows:
        row.extra["process_peak_rss_gib"] = round(max(peak, peak_before) / 2**20, 2)
    return rows


def bench_metrics_spedtest() -> list[Row]:
    lake = spedtest_lake()
    return [] if lake is None else _metrics_case(lake, "spedtest", "VPR-Bench precomputed matrices")


def bench_metrics_nordland() -> list[Row]:
    lake, how = nordland_lake()
    return [] if lake is None else _metrics_case(lake, "nordland", how)


# ---------------------------------------------------------------- complementarity


def bench_complementarity() -> list[Row]:
    lake = spedtest_lake()
    if lake is None:
        return []
    ds = "spedtest"
    q, r = lakeio.shape(lake, ds)
    techs = lakeio.techniques(lake, ds)

    eng = Engine(lake.root)  # one session per case, as a user's (untimed: ~40 ms of views)


    def ours():
        return pair_table(eng, ds)

    def kernel(outs):
        correct = np.stack([outs[t].correct for t in techs], axis=1)
        matches = np.stack([outs[t].top1_ref_id for t in techs], axis=1)
        return rn.pair_table(correct, matches)

    outs = lakeio.outcomes(lake, ds, techs, q)

    def loop():
        o = lakeio.outcomes(lake, ds, techs, q)
        return loops.pair_table({t: o[t].correct.tolist() for t in techs}, {t: o[t].top1_ref_id.tolist() for t in techs})

    cols = ["both_correct", "primary_only", "secondary_only", "both_wrong", "complementarity", "mape", "jaccard_overlap"]

    def check_np(frame: pl.DataFrame, got: dict[str, np.ndarray]) -> None:
        index = {t: i for i, t in enumerate(techs)}
        for row in frame.iter_rows(named=True):
            i, j = index[row["primary"]], index[row["secondary"]]
            for col in cols:
                _close(float(row[col]), float(got[col][i, j]), f"{row['primary']}/{row['secondary']} {col}")

    def check_loop(frame: pl.DataFrame, got: dict) -> None:
        for row in frame.iter_rows(named=True):
            for col in cols:
                _close(float(row[col]), float(got[(row["primary"], row["secondary"])][col]), col)

    n_pairs = len(techs) * (len(techs) - 1)
    return compare("complementarity all pairs", shape(ds, q, r, len(techs), pairs=n_pairs), ours,
                   {"numpy": lambda: kernel(lakeio.outcomes(lake, ds, techs, q)),
                    "numpy_in_memory": lambda: kernel(outs), "loop": loop},
                   check={"numpy": check_np, "numpy_in_memory": check_np, "loop": check_loop})


# ---------------------------------------------------------------- SwitchHit


def _evidence(outs: dict[str, lakeio.Outcomes], techs: list[str], q: int, folds: int):
    fold = rn.contiguous_folds(q, folds)
    ev = [rn.evidence(outs[t].top1_score, outs[t].correct, fold, folds) for t in techs]
    return (np.stack([e[0] for e in ev]), np.stack([e[1] for e in ev]), np.stack([e[2] for e in ev]))


def bench_switchhit() -> list[Row]:
    lake = spedtest_lake()
    if lake is None:
        return []
    ds, size, folds = "spedtest", 3, 4
    q, r = lakeio.shape(lake, ds)
    techs = lakeio.techniques(lake, ds)
    config = SwitchHitConfig(folds=folds)
    runs = combination_runs(techs, size)
    index = {t: i for i, t in enumerate(techs)}
    run_idx = np.array([[index[t] for t in run] for run in runs])

    eng = Engine(lake.root)  # one session per case, as a user's (untimed: ~40 ms of views)


    def ours():
        return switchhit_combinations(eng, ds, techs, size, config)

    def kernel(outs):
        post, lm, lnm = _evidence(outs, techs, q, folds)
        chosen_pos = rn.switchhit(run_idx, post, lm, lnm)
        chosen = np.take_along_axis(run_idx, chosen_pos, axis=1)
        correct = np.stack([outs[t].correct for t in techs])[chosen, np.arange(q)]
        return chosen, correct.sum(axis=1)  # per (run, query) technique, per-run n_correct

    outs = lakeio.outcomes(lake, ds, techs, q)
    n_loop = pick(len(runs), 12)  # quick mode: a sample of the runs

    def loop():
        o = lakeio.outcomes(lake, ds, techs, q)
        data = {t: loops.switchhit_rows(o[t].top1_ref_id, o[t].top1_score, o[t].correct) for t in techs}
        return loops.switchhit(data, runs[:n_loop], config)

    def ours_chosen(result) -> dict[str, np.ndarray]:
        decisions = result[1]
        out = {}
        for (combo,), part in decisions.sort("query_id").group_by(["combination"], maintain_order=True):
            out[combo] = np.array([index[t] for t in part["chosen"].to_list()])
        return out

    def check_np(result, got) -> None:
        mine = ours_chosen(result)
        for k, run in enumerate(runs):
            bad = np.flatnonzero(mine["+".join(run)] != got[0][k])
            if bad.size:
                raise AssertionError(f"run {run}: {bad.size} queries choose differently, e.g. query {bad[0]}")

    def check_loop(result, got) -> None:
        mine = ours_chosen(result)
        for run, decided in zip(runs, got, strict=False):
            theirs = np.array([index[d["chosen"]] for d in decided])
            if not np.array_equal(mine["+".join(run)], theirs):
                raise AssertionError(f"run {run}: the loop chooses differently")

    data = shape(ds, q, r, len(techs), runs=len(runs), folds=folds)
    return compare(f"SwitchHit all {size}-combinations", data, ours,
                   {"numpy": lambda: kernel(lakeio.outcomes(lake, ds, techs, q)),
                    "numpy_in_memory": lambda: kernel(outs), "loop": loop},
                   check={"numpy": check_np, "numpy_in_memory": check_np, "loop": check_loop},
                   per_query={"loop": len(runs) / n_loop},
                   extra={"loop_runs_timed": n_loop, "total_runs": len(runs)})


# ---------------------------------------------------------------- SwitchFuse


def _np_switchfuse(outs, mats, techs, unit_lists, union, q, folds, gt_mask):
    """Every SwitchFuse system of analytics.switchfuse in numpy: n_correct and PR metrics by system."""
    index = {t: i for i, t in enumerate(techs)}
    post, lm, lnm = _evidence(outs, techs, q, folds)
    correct = np.stack([outs[t].correct for t in techs])
    rows = np.arange(q)
    units = {t: rn.normalised_units(mats[t]) for t in union}
    systems = {}
    selected = np.zeros((len(union), q), bool)
    upos = {t: i for i, t in enumerate(union)}
    for name, members in [*unit_lists, ("union", union)]:
        ids = np.array([[index[t] for t in members]])
        pos = rn.switchhit(ids, post, lm, lnm)[0]
        chosen = ids[0][pos]
        systems[f"switchhit_{name}"] = (correct[chosen, rows], post[chosen, rows])
        if name != "union":
            selected[[upos[techs[c]] for c in chosen], rows] = True
    fold = rn.contiguous_folds(q, folds)

    def fused(sel):
        ref, score = rn.fuse([units[t] for t in union], sel)
        return gt_mask[rows, ref], score

    systems["switchfuse"] = fused(selected)
    mpf = np.zeros_like(selected)
    for f in range(folds):
        train = fold != f
        best = sorted(union, key=lambda t: (-int(correct[index[t], train].sum()), t))[:3]
        for t in best:
            mpf[upos[t], fold == f] = True
    systems["mpf"] = fused(mpf)
    systems["fuse_all"] = fused(np.ones_like(selected))
    for t in union:
        systems[t] = (outs[t].correct, outs[t].top1_score)
    return {name: {"n_correct": int(c.sum()), **rn.pr_metrics(c, s)} for name, (c, s) in systems.items()}


def _loop_switchfuse(outs, mats, techs, unit_lists, union, q, folds, gt, config):
    data = {t: loops.switchhit_rows(outs[t].top1_ref_id, outs[t].top1_score, outs[t].correct) for t in techs}
    systems, picks = {}, [[] for _ in range(q)]
    for name, members in [*unit_lists, ("union", union)]:
        decided = loops.ref_switchhit.switchhit(data, list(members), config)
        systems[f"switchhit_{name}"] = ([d["correct"] for d in decided], [d["posterior"] for d in decided])
        if name != "union":
            for d in decided:
                picks[d["query_id"]].append(d["chosen"])
    fold = rn.contiguous_folds(q, folds)

    def fused(choose):
        c, s = [], []
        for i in range(q):
            ref, score = loops.fuse_query([mats[t][i] for t in sorted(set(choose(i)))])
            c.append(ref in gt[i])
            s.append(score)
        return c, s

    systems["switchfuse"] = fused(lambda i: picks[i])
    best = {f: sorted(union, key=lambda t, f=f: (-int(outs[t].correct[fold != f].sum()), t))[:3] for f in range(folds)}
    systems["mpf"] = fused(lambda i: best[int(fold[i])])
    systems["fuse_all"] = fused(lambda i: union)
    for t in union:
        systems[t] = (outs[t].correct.tolist(), outs[t].top1_score.tolist())
    return {name: {"n_correct": int(sum(c)), **loops.pr_loop(list(c), [float(x) for x in s])}
            for name, (c, s) in systems.items()}


def bench_switchfuse() -> list[Row]:
    lake = spedtest_lake()
    if lake is None:
        return []
    ds, folds = "spedtest", 4
    q, r = lakeio.shape(lake, ds)
    techs = lakeio.techniques(lake, ds)
    config = SwitchHitConfig(folds=folds)
    units, _ = resolve_units(load_units()[0], techs)
    unit_lists = [(u.name, list(u.techniques)) for u in units]
    union = union_techniques(units)

    eng = Engine(lake.root)  # one session per case, as a user's (untimed: ~40 ms of views)


    def ours():
        return switchfuse(eng, ds, units, config)

    def load():
        return (lakeio.outcomes(lake, ds, techs, q), lakeio.similarities(lake, ds, union, q, r),
                lakeio.gt_matrix(lake, ds, q, r))

    outs, mats, g = load()

    def numpy_full():
        o, m, gg = load()
        return _np_switchfuse(o, m, techs, unit_lists, union, q, folds, gg)

    def loop():
        o = lakeio.outcomes(lake, ds, techs, q)
        m = lakeio.similarities(lake, ds, union, q, r)
        return _loop_switchfuse(o, m, techs, unit_lists, union, q, folds, lakeio.gt_lists(lake, ds, q), config)

    def check(result, got) -> None:
        for row in result.summary.iter_rows(named=True):
            theirs = got[row["system"]]
            if int(row["n_correct"]) != theirs["n_correct"]:
                raise AssertionError(f"{row['system']}: n_correct {row['n_correct']} != {theirs['n_correct']}")
            for col in ("auc_pr", "ep"):
                _close(float(row[col]), theirs[col], f"{row['system']} {col}")

    data = shape(ds, q, r, len(union), units=len(units), folds=folds)
    return compare("SwitchFuse default units", data, ours,
                   {"numpy": numpy_full,
                    "numpy_in_memory": lambda: _np_switchfuse(outs, mats, techs, unit_lists, union, q, folds, g),
                    "loop": loop},
                   check=check, extra={"systems": "switchfuse, switchhit per unit + union, mpf, fuse_all, members"})
