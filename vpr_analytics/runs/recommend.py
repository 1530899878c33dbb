"""`vpr recommend`: the nested-CV recommendation (docs/methods.md §14), stored for the report."""

from __future__ import annotations

import time
from datetime import UTC, datetime

import polars as pl
import pyarrow as pa

from ..analytics.recommend import FoldPick, Recommendation, to_dict
from ..analytics.recommend_families import FAMILIES, recommend
from ..engine import Engine
from ..lake import Lake
from ..progress import Progress
from ..results import write_results
from ..schema import schema
from ..settings import RecommendSettings
from ..settings.analyses import RECOMMEND_FAMILIES

assert tuple(FAMILIES) == RECOMMEND_FAMILIES, "the settings' family list follows the registry"


def summary_row(rec: Recommendation) -> pl.DataFrame:
    """The recommendation as one row of the result table recommendations."""
    d = to_dict(rec)
    r, b, m, f = d["recommended"], d["best_single"], d["mcnemar"], d["final_pick"]
    row = {
        "dataset": rec.dataset, "train_dataset": rec.train_dataset, "evaluation": d["evaluation"],
        "folds": int(rec.settings.folds), "max_cost": rec.settings.max_cost, "families": ",".join(rec.families),
        "n_candidates": len(rec.candidates), "n_queries": rec.n_queries, "pick": f["candidate"],
        "pick_family": f["family"], "pick_cost": f["cost"], "in_sample_n_correct": f["in_sample_n_correct"],
        "in_sample_n_queries": f["in_sample_n_queries"], "in_sample_accuracy": f["in_sample_accuracy"],
        "held_out_n_correct": r["held_out_n_correct"], "held_out_accuracy": r["held_out_accuracy"],
        "held_out_accuracy_low": r["held_out_accuracy_low"], "held_out_accuracy_high": r["held_out_accuracy_high"],
        "optimism_accuracy": d["optimism_accuracy"], "optimism_queries": d["optimism_queries"],
        "best_single": b["final_pick"], "best_single_n_correct": b["held_out_n_correct"],
        "best_single_accuracy": b["held_out_accuracy"], "best_single_accuracy_low": b["held_out_accuracy_low"],
        "best_single_accuracy_high": b["held_out_accuracy_high"], "n_sf": m["n_first_only"],
        "n_fs": m["n_second_only"], "z": m["z"], "p": m["p_value"], "significant": m["significant"],
        "created_at": datetime.now(UTC),
    }
    return _frame("recommendations", [row])


def _frame(table: str, rows: list[dict]) -> pl.DataFrame:
    """Rows typed by the table's declared schema (data_schema/<table>.toml)."""
    frame = pl.from_arrow(pa.Table.from_pylist(rows, schema=schema(table).arrow_schema()))
    assert isinstance(frame, pl.DataFrame)
    return frame


def fold_rows(rec: Recommendation) -> pl.DataFrame:
    """Per outer fold: the pick, best-single's pick and each family's best (result table recommend_folds)."""
    now = datetime.now(UTC)

    def rows(picks: list[FoldPick], role: str) -> list[dict]:
        return [{"dataset": rec.dataset, "train_dataset": rec.train_dataset, "fold": p.fold, "role": role,
                 "family": p.family, "candidate": p.candidate, "cost": p.cost, "train_n_correct": p.train_n_correct,
                 "train_n_queries": p.train_n_queries, "held_out_n_correct": p.held_out_n_correct,
                 "held_out_n_queries": p.held_out_n_queries, "created_at": now} for p in picks]
    out = rows(rec.recommended.folds, "pick") + rows(rec.best_single.folds, "best_single") + \
        rows(rec.family_best, "family")
    return _frame("recommend_folds", out)


def run_recommend(engine: Engine, lake: Lake, dataset: str, settings: RecommendSettings, *,
                  train_dataset: str | None = None, techniques: list[str] | None = None, save: bool = True,
                  wait: bool = True, progress: bool = True) -> Recommendation:
    """The recommendation for `dataset` (docs/methods.md §14) with a progress line (one step per
    family), stored (with `save`) as the (dataset, train_dataset) partitions of recommendations
    and recommend_folds, in one transaction."""
    start = time.monotonic()
    from ..analytics.recommend_families import parse_families

    n = len(parse_families(settings.families))
    label = f"recommend {dataset}" + (f" (trained on {train_dataset})" if train_dataset else "")
    with Progress(n, label, unit="families", enabled=progress) as bar:
        rec = recommend(engine, dataset, settings, train_dataset=train_dataset, techniques=techniques,
                        progress=lambda _: bar.update())
    rec.seconds = time.monotonic() - start
    if save:
        part = {"dataset": rec.dataset, "train_dataset": rec.train_dataset}
        write_results(lake, [("recommendations", summary_row(rec), part), ("recommend_folds", fold_rows(rec), part)], wait=wait)
    return rec
