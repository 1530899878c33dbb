"""SwitchFuse (docs/methods.md §5): each unit picks one technique per query by SwitchHit, the picks are fused.

Compared, on the same queries and folds, with SwitchHit on each unit and on the union of the
units' lists, the MPF baseline (the best `mpf_size` techniques of the training folds fused),
"fuse all" (every technique of the units fused) and each technique alone.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime

import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..lake import Lake
from ..results import Result, write_results
from ..schema import schema
from ..settings.analyses import MpfSettings
from . import catalog, fusion
from .folds import fold_frame
from .metrics import alone_outcomes, system_metrics
from .significance import comparison_family, with_wilson
from .switchhit import SwitchHitConfig, decide, prepare, runs_frame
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
    system_outcomes: pl.DataFrame  # system, query_id, correct, score, match_ref_id, cost
    params: dict = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    sizes: dict[str, int] = field(default_factory=dict)  # system -> how many techniques it draws on

    @property
    def run(self) -> str:
        """The id of the run's settings: switchfuse-<10 hex digits of a hash of `params`>."""
        return "switchfuse-" + hashlib.sha1(json.dumps(self.params, sort_keys=True).encode()).hexdigest()[:10]


OUTCOME_COLUMNS = ["system", "query_id", "correct", "score", "match_ref_id", "cost"]


def _unit_decisions(decisions: pl.DataFrame, techniques: list[str], system: str) -> pl.DataFrame:
    """query_id, technique (the pick), correct, score (its posterior), system, match_ref_id, cost
    (techniques_run) and ran (the techniques whose scores it needed) of one SwitchHit run.

    A query answered without a switch ran the primary; with switches it ran its path, or every
    member when the ranking needed them all (techniques_run says which, docs/methods.md §4)."""
    return decisions.select(pl.col("query_id").cast(pl.Int32), pl.col("chosen").alias("technique"), "correct",
                            pl.col("posterior").cast(pl.Float64).alias("score"), pl.lit(system).alias("system"),
                            pl.col("top1_ref_id").cast(pl.Int32).alias("match_ref_id"),
                            pl.col("techniques_run").cast(pl.Int32).alias("cost"),
                            pl.when(pl.col("techniques_run") == pl.col("path").list.len()).then(pl.col("path"))
                            .otherwise(pl.lit(list(techniques), pl.List(pl.String))).alias("ran"))


def _outcomes(frame: pl.DataFrame, system: str, cost: pl.Expr | None = None) -> pl.DataFrame:
    """A fused result as system outcome rows; cost = the techniques fused unless given."""
    return frame.select(pl.lit(system).alias("system"), pl.col("query_id").cast(pl.Int64), "correct",
                        pl.col("fused_score").alias("score"), pl.col("fused_ref_id").cast(pl.Int32).alias("match_ref_id"),
                        (pl.col("n_fused") if cost is None else cost).cast(pl.Int32).alias("cost"))


def _alone(engine: Engine, dataset: str, techniques: list[str]) -> pl.DataFrame:
    """Each technique alone as system outcome rows (top-1 match and score, cost 1)."""
    return alone_outcomes(engine, dataset, techniques).with_columns(
        pl.col("query_id").cast(pl.Int64), pl.col("match_ref_id").cast(pl.Int32), pl.col("cost").cast(pl.Int32))


def switchfuse(engine: Engine, dataset: str, units: list[Unit], config: SwitchHitConfig, *,
               mpf_size: int = MpfSettings.mpf_size, eps: float = fusion.EPS, source: str = "units file") -> SwitchFuseResult:
    """Run SwitchFuse and its comparisons on `dataset` (see the module docstring).

    The evidence is fitted once for the units' techniques and every SwitchHit (each unit, the
    union) is decided together; the three fusions (SwitchFuse's picks, MPF, fuse all) are one
    query, their rescue analysis another."""
    units, notes = resolve_units(units, catalog.dataset_techniques(engine, dataset), source)
    union = union_techniques(units)
    query_ids = catalog.dataset_query_ids(engine, dataset, union)
    if query_ids.size == 0:
        raise VprError(f"no outcomes for dataset {dataset!r} in the lake (ingest it first)")
    folds = fold_frame(query_ids, config.folds, config.fold_order, config.seed)
    lists = [list(u.techniques) for u in units] + [union]
    prepared = prepare(engine, dataset, union, config)
    decided = decide(prepared, runs_frame(lists), config).partition_by("run", as_dict=True, include_key=False)

    picks, systems, ran = [], [], []
    for index, unit in enumerate(units):
        if len(unit.techniques) == 1:
            notes.append(f"unit {unit.name} has one technique in this dataset ({unit.techniques[0]}): it picks it always")
        # a one-technique list is allowed by decide and equals that technique
        dec = _unit_decisions(decided[(index,)], list(unit.techniques), f"switchhit_{unit.name}")
        picks.append(dec.select(pl.col("query_id").cast(pl.Int32), pl.lit(unit.name).alias("unit"),
                                pl.lit(index, pl.Int32).alias("unit_index"), "technique"))
        ran.append(dec.select("query_id", pl.col("ran").alias("technique")).explode("technique"))
        systems.append(dec.select("system", pl.col("query_id").cast(pl.Int64), "correct", "score", "match_ref_id",
                                  "cost"))
    union_dec = _unit_decisions(decided[(len(units),)], union, "switchhit_union")
    systems.append(union_dec.select("system", pl.col("query_id").cast(pl.Int64), "correct", "score", "match_ref_id",
                                    "cost"))
    # SwitchFuse's cost per query: every technique some unit ran (the fused ones among them)
    ran_per_query = pl.concat(ran).group_by("query_id").agg(pl.col("technique").n_unique().alias("n_ran"))

    selections = (pl.concat(picks).join(folds, on="query_id", how="left")
                  .select("query_id", "fold", "unit", "unit_index", "technique").sort("query_id", "unit_index"))
    size = min(mpf_size, len(union))
    if mpf_size > len(union):
        notes.append(f"MPF fuses all {len(union)} techniques of the units (fewer than --mpf-size {mpf_size})")
    mpf_choice = fusion.mpf_choice(engine, dataset, union, folds, size=size)
    selection = pl.concat([
        selections.select(pl.lit("switchfuse").alias("system"), "query_id", "technique"),
        fusion.mpf_selection(folds, mpf_choice).select(pl.lit("mpf").alias("system"), "query_id", "technique"),
        fusion.fixed_selection(query_ids, union).select(pl.lit("fuse_all").alias("system"), "query_id", "technique"),
    ])
    fused_all, rescued = fusion.fuse_and_rescue(engine, dataset, selection, eps=eps)
    by_system = fused_all.partition_by("system", as_dict=True, include_key=False)
    fused, mpf_fused, fuse_all = by_system[("switchfuse",)], by_system[("mpf",)], by_system[("fuse_all",)]
    rescue = rescued.filter(pl.col("system") == "switchfuse").drop("system")
    notes += [n for n in (fusion.exactness_note(f, name) for f, name in
                          ((fused, "switchfuse"), (mpf_fused, "mpf"), (fuse_all, "fuse_all"))) if n]
    alone = _alone(engine, dataset, union)
    fused_cost = fused.join(ran_per_query, on="query_id", how="left")

    outcomes = pl.concat([_outcomes(fused_cost, "switchfuse", pl.col("n_ran")), *systems, _outcomes(mpf_fused, "mpf"),
                          _outcomes(fuse_all, "fuse_all"), alone.select(OUTCOME_COLUMNS)],
                         how="vertical_relaxed")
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
    sizes = {"switchfuse": len(union), **{f"switchhit_{u.name}": len(u.techniques) for u in units},
             "switchhit_union": len(union), "mpf": size, "fuse_all": len(union), **{t: 1 for t in union}}
    return SwitchFuseResult(dataset, units, summary, decisions, selections, rescue, mpf_choice, outcomes,
                            params, notes, sizes)


def result_tables(result: SwitchFuseResult) -> dict[str, pl.DataFrame]:
    """The run as rows of the result tables declared in data_schema/switchfuse_*.toml."""
    ds = pl.lit(result.dataset).alias("dataset")
    fused_sets = (result.selections.group_by("query_id")
                  .agg(pl.col("technique").unique().sort().alias("fused_techniques")))
    decisions = (result.decisions.select("query_id", "fold", "fused_ref_id", "fused_score", "n_fused", "correct")
                 .join(fused_sets, on="query_id")
                 .join(result.rescue.select("query_id", "n_selected_correct", pl.col("status").alias("rescue_status")),
                       on="query_id"))
    summary = with_wilson(result.summary, after=None).with_columns(
        ds, pl.lit(json.dumps(result.params, sort_keys=True)).alias("params"), pl.lit(result.run).alias("run"),
        pl.lit(datetime.now(UTC)).alias("created_at"),
        pl.col("system").replace_strict(result.sizes, default=None, return_dtype=pl.Int32).alias("n_techniques"))
    return {
        "switchfuse_summary": summary,
        "switchfuse_decisions": decisions.with_columns(ds),
        "switchfuse_selections": result.selections.with_columns(ds),
        "switchfuse_mpf_choice": result.mpf_choice.with_columns(ds),
        "switchfuse_outcomes": result.system_outcomes.with_columns(ds, pl.col("query_id").cast(pl.Int32)),
    }


def write_switchfuse(lake: Lake, result: SwitchFuseResult, *, wait: bool = True,
                     extra: Sequence[Result] = ()) -> None:
    """Replace the dataset's partition of every SwitchFuse result table, and the `extra` result
    partitions (what else the run stores), in one transaction."""
    tables = result_tables(result)
    write_results(lake, [*((name, frame.select(schema(name).column_names), {"dataset": result.dataset})
                           for name, frame in tables.items()), *extra], wait=wait)


COMPARE_COLUMNS = ["first", "second", "n_first_only", "n_second_only", "z", "p", "p_holm", "significant",
                   "z_significant"]


def switchfuse_comparison(engine: Engine, result: SwitchFuseResult) -> pl.DataFrame:
    """Each ensemble system of the run against the dataset's best single technique and against
    MPF (first = the system, second = the reference), one Holm family (docs/methods.md §7).
    Columns COMPARE_COLUMNS."""
    from .leaderboard import best_technique

    best = best_technique(engine, result.dataset)
    long = result.system_outcomes.select("system", "query_id", "correct")
    if best not in long["system"].unique().to_list():
        long = pl.concat([long, _alone(engine, result.dataset, [best]).select("system", "query_id", "correct")])
    techniques = set(union_techniques(result.units))
    ensembles = [s for s in result.summary["system"].to_list() if s not in techniques]
    return comparison_family(engine, long, ensembles, [best, "mpf"], pairs=False, p_name="p").select(COMPARE_COLUMNS)
