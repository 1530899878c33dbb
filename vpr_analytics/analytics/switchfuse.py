"""SwitchFuse (docs/methods.md §5): each unit picks one technique per query by SwitchHit, the picks are fused.

Compared, on the same queries and folds, with SwitchHit on each unit and on the union of the
units' lists, the MPF baseline (the best `mpf_size` techniques of the training folds fused),
"fuse all" (every technique of the units fused) and each technique alone.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field

import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..lake import Lake
from ..schema import schema
from . import catalog, fusion
from .folds import fold_frame
from .metrics import system_metrics, technique_outcomes
from .switchhit import SwitchHitConfig, switchhit_decisions
from .units import Unit, resolve_units, union_techniques

SUMMARY_COLUMNS = ["system", "n_correct", "accuracy", "auc_pr", "ep"]
RESULT_TABLES = ("switchfuse_summary", "switchfuse_decisions", "switchfuse_selections", "switchfuse_mpf_choice",
                 "switchfuse_outcomes")


@dataclass
class SwitchFuseResult:
    """Everything one SwitchFuse run computed (compute first, display after)."""

    dataset: str
    units: list[Unit]
    summary: pl.DataFrame  # system_metrics columns, systems in display order
    decisions: pl.DataFrame  # query_id, fold, <unit>..., fused_ref_id, fused_score, n_fused, correct
    selections: pl.DataFrame  # query_id, fold, unit, unit_index, technique
    rescue: pl.DataFrame  # query_id, n_selected, n_selected_correct, fused_correct, status
    mpf_choice: pl.DataFrame  # fold, technique, rank, train_n_correct, train_n_queries, train_accuracy
    system_outcomes: pl.DataFrame  # system, query_id, correct, score
    params: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def _unit_decisions(engine: Engine, dataset: str, techniques: list[str], config: SwitchHitConfig,
                    system: str) -> pl.DataFrame:
    """query_id, technique (the pick), correct, score (its posterior), system: SwitchHit on `techniques`."""
    dec = switchhit_decisions(engine, dataset, list(techniques), config)
    return dec.select(pl.col("query_id").cast(pl.Int32), pl.col("chosen").alias("technique"), "correct",
                      pl.col("posterior").cast(pl.Float64).alias("score"), pl.lit(system).alias("system"))


def _outcomes(frame: pl.DataFrame, system: str) -> pl.DataFrame:
    return frame.select(pl.lit(system).alias("system"), pl.col("query_id").cast(pl.Int64), "correct",
                        pl.col("fused_score").alias("score"))


def switchfuse(engine: Engine, dataset: str, units: list[Unit], config: SwitchHitConfig, *,
               mpf_size: int = 3, eps: float = fusion.EPS, source: str = "units file") -> SwitchFuseResult:
    """Run SwitchFuse and its comparisons on `dataset` (see the module docstring)."""
    units, notes = resolve_units(units, catalog.dataset_techniques(engine, dataset), source)
    query_ids = catalog.dataset_query_ids(engine, dataset)
    if query_ids.size == 0:
        raise VprError(f"no outcomes for dataset {dataset!r} in the lake (ingest it first)")
    folds = fold_frame(query_ids, config.folds, config.fold_order, config.seed)
    union = union_techniques(units)

    picks, systems = [], []
    for index, unit in enumerate(units):
        if len(unit.techniques) == 1:
            notes.append(f"unit {unit.name} has one technique in this dataset ({unit.techniques[0]}): it picks it always")
        # a one-technique list is allowed by switchhit_decisions and equals that technique
        dec = _unit_decisions(engine, dataset, list(unit.techniques), config, f"switchhit_{unit.name}")
        picks.append(dec.select(pl.col("query_id").cast(pl.Int32), pl.lit(unit.name).alias("unit"),
                                pl.lit(index, pl.Int32).alias("unit_index"), "technique"))
        systems.append(dec.select("system", pl.col("query_id").cast(pl.Int64), "correct", "score"))
    union_dec = _unit_decisions(engine, dataset, union, config, "switchhit_union")
    systems.append(union_dec.select("system", pl.col("query_id").cast(pl.Int64), "correct", "score"))

    selections = (pl.concat(picks).join(folds, on="query_id", how="left")
                  .select("query_id", "fold", "unit", "unit_index", "technique").sort("query_id", "unit_index"))
    fused = fusion.fuse_selection(engine, dataset, selections.select("query_id", "technique"), eps=eps)
    rescue = fusion.rescue(engine, dataset, selections.select("query_id", "technique"), fused)
    mpf_fused, mpf_choice = fusion.mpf(engine, dataset, union, folds, size=min(mpf_size, len(union)), eps=eps)
    if mpf_size > len(union):
        notes.append(f"MPF fuses all {len(union)} techniques of the units (fewer than --mpf-size {mpf_size})")
    fuse_all = fusion.fuse_fixed(engine, dataset, union, eps=eps)
    notes += [n for n in (fusion.exactness_note(f, name) for f, name in
                          ((fused, "switchfuse"), (mpf_fused, "mpf"), (fuse_all, "fuse_all"))) if n]
    alone = technique_outcomes(engine, dataset, union)

    outcomes = pl.concat([_outcomes(fused, "switchfuse"), *systems, _outcomes(mpf_fused, "mpf"),
                          _outcomes(fuse_all, "fuse_all"),
                          alone.select("system", pl.col("query_id").cast(pl.Int64), "correct",
                                       pl.col("score").cast(pl.Float64))], how="vertical_relaxed")
    order = ["switchfuse", *[f"switchhit_{u.name}" for u in units], "switchhit_union", "mpf", "fuse_all",
             *sorted(union)]
    summary = (system_metrics(engine, outcomes)
               .join(pl.DataFrame({"system": order, "_order": list(range(len(order)))}), on="system")
               .sort("_order").drop("_order"))

    wide = selections.pivot(on="unit", index="query_id", values="technique")
    decisions = (folds.join(wide, on="query_id", how="inner")
                 .join(fused.select("query_id", "fused_ref_id", "fused_score", "n_fused", "correct"), on="query_id")
                 .select("query_id", "fold", *[u.name for u in units], "fused_ref_id", "fused_score", "n_fused", "correct")
                 .sort("query_id"))
    params = {**dataclasses.asdict(config), "mpf_size": mpf_size, "eps": eps, "units_file": source,
              "units": {u.name: list(u.techniques) for u in units}}
    return SwitchFuseResult(dataset, units, summary, decisions, selections, rescue, mpf_choice, outcomes,
                            params, notes)


def result_tables(result: SwitchFuseResult) -> dict[str, pl.DataFrame]:
    """The run as rows of the result tables declared in data_schema/switchfuse_*.toml."""
    ds = pl.lit(result.dataset).alias("dataset")
    fused_sets = (result.selections.group_by("query_id")
                  .agg(pl.col("technique").unique().sort().alias("fused_techniques")))
    decisions = (result.decisions.select("query_id", "fold", "fused_ref_id", "fused_score", "n_fused", "correct")
                 .join(fused_sets, on="query_id")
                 .join(result.rescue.select("query_id", "n_selected_correct", pl.col("status").alias("rescue_status")),
                       on="query_id"))
    return {
        "switchfuse_summary": result.summary.with_columns(ds, pl.lit(json.dumps(result.params, sort_keys=True))
                                                          .alias("params")),
        "switchfuse_decisions": decisions.with_columns(ds),
        "switchfuse_selections": result.selections.with_columns(ds),
        "switchfuse_mpf_choice": result.mpf_choice.with_columns(ds),
        "switchfuse_outcomes": result.system_outcomes.with_columns(ds, pl.col("query_id").cast(pl.Int32)),
    }


def write_switchfuse(lake: Lake, result: SwitchFuseResult, *, wait: bool = True) -> None:
    """Replace the dataset's partition of every SwitchFuse result table, in one transaction."""
    tables = result_tables(result)
    for name in tables:
        if schema(name).kind != "result":
            raise VprError(f"table {name} is not a result table")
    with lake.transaction(wait=wait) as tx:
        for name, frame in tables.items():
            tx.replace(name, dataset=result.dataset)
            tx.write(name, frame.select(schema(name).column_names), origin=f"switchfuse {result.dataset}")
