"""`vpr recommend`'s grid on SPEDTEST (docs/methods.md §14): 707 candidates, 4 outer folds, nested.

Ours: the whole nested grid (analytics.recommend_families.recommend). Baseline `per_candidate`:
what a script calling the analyses one candidate at a time would run for the in-sample fit
alone (the outer folds' cross-validation: `fusion.fuse_fixed` per fusion subset,
`switchhit_decisions` per SwitchHit run), timed on a sample of the candidates and scaled to the
grid's 525 fusion and SwitchHit candidates; the nested procedure needs that 5 times (4 outer
fits and the final one), so the ratio understates our lead. Checked: the sampled candidates'
outcomes equal fit F of the grid.
"""

from __future__ import annotations

import numpy as np

from vpr_analytics.analytics import fusion
from vpr_analytics.analytics.recommend_families import recommend
from vpr_analytics.analytics.switchhit import switchhit_decisions
from vpr_analytics.engine import Engine
from vpr_analytics.settings import RecommendSettings, SwitchHitSettings

from . import lakeio
from .data import spedtest_lake
from .harness import Row, compare, pick, shape


def bench_recommend() -> list[Row]:
    lake = spedtest_lake()
    if lake is None:
        return []
    ds = "spedtest"
    q, r = lakeio.shape(lake, ds)
    techs = lakeio.techniques(lake, ds)
    eng = Engine(lake.root)
    settings = RecommendSettings()
    n_sample = pick(4, 1)
    fused = [("amosnet", "densevlad", "hog"), ("calc", "hog"), ("cohog", "hybridnet", "netvlad"),
             ("alexnet_vpr", "regionvlad")][:n_sample]
    runs = [["amosnet", "densevlad", "hog"], ["hog", "calc", "cohog"], ["netvlad", "amosnet", "cohog"],
            ["calc", "hog", "netvlad"]][:n_sample]

    def ours():
        return recommend(eng, ds, settings)

    def per_candidate():
        out = {"fuse:" + "+".join(s): fusion.fuse_fixed(eng, ds, list(s)).sort("query_id")["correct"].to_numpy()
               for s in fused}
        for run in runs:
            dec = switchhit_decisions(eng, ds, run, SwitchHitSettings(folds=settings.folds))
            out["switchhit:" + ">".join(run)] = dec["correct"].to_numpy()
        return out

    def check(rec, got) -> None:
        names = [c.name for c in rec.candidates]
        assert len(names) == 707, len(names)
        del names  # fit F of the grid is recomputed below from the same families
        from vpr_analytics.analytics.recommend_families import FusionFamily, SwitchHitFamily, load_data

        data = load_data(eng, ds, settings)
        for family in (FusionFamily(), SwitchHitFamily()):
            mine = [c for c in family.candidates(data) if c.name in got]
            decided = family.decide(data, mine)
            for i, c in enumerate(mine):
                if not np.array_equal(decided[i, data.plan.n_folds], got[c.name]):
                    raise AssertionError(f"{c.name}: the grid's in-sample outcomes differ from the analysis'")

    n_grid = 165 + 360
    return compare("recommend grid (nested, 4 outer folds)", shape(ds, q, r, len(techs), candidates=707, folds=4),
                   ours, {"per_candidate": per_candidate}, check=check, repeat=pick(3, 1),
                   per_query={"per_candidate": n_grid / (2 * n_sample)},
                   extra={"baseline_candidates_timed": 2 * n_sample, "grid_candidates": 707},
                   targets={"per_candidate": 1.0})
