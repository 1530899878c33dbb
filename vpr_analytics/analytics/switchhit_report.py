"""What SwitchHit's decisions mean: summary per system, comparisons with each member
(McNemar, AUC-PR/EP with the posterior as score), many combinations at once, lake writes."""

from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Sequence
from datetime import UTC, datetime

import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..lake import Lake
from ..results import Result, write_results
from ..settings.base import Settings
from .significance import discordant_counts, reference_counts, with_significance, with_wilson
from .switchhit import SwitchHitConfig, check_techniques, decide, prepare, runs_frame

SYSTEM = "switchhit"
SUMMARY_COLUMNS = ["system", "n_correct", "accuracy", "share_chosen"]


def member_outcomes(engine: Engine, dataset: str, techniques: list[str]) -> pl.DataFrame:
    """(system, query_id, correct, score) of each member alone: its top-1 match and score."""
    from .metrics import technique_outcomes

    return technique_outcomes(engine, dataset, techniques).sort("system", "query_id")


def switchhit_summary(decisions: pl.DataFrame, members: pl.DataFrame, techniques: list[str]) -> pl.DataFrame:
    """One row per member (input order) and `switchhit`: system, n_correct, accuracy,
    share_chosen (a member's share of the queries SwitchHit answered with it; the switchhit
    row's is their total, 1.0)."""
    n = decisions.height
    order = pl.DataFrame({"system": techniques, "_pos": list(range(len(techniques)))})
    alone = members.group_by("system").agg(pl.col("correct").sum().cast(pl.Int64).alias("n_correct"))
    shares = decisions.group_by("chosen").agg((pl.len() / n).alias("share_chosen"))
    rows = (order.join(alone, on="system", how="left")
            .join(shares, left_on="system", right_on="chosen", how="left")
            .sort("_pos")
            .select("system", pl.col("n_correct").fill_null(0), (pl.col("n_correct").fill_null(0) / n).alias("accuracy"),
                    pl.col("share_chosen").fill_null(0.0)))
    n_sh = int(decisions["correct"].sum())
    own = pl.DataFrame({"system": [SYSTEM], "n_correct": [n_sh], "accuracy": [n_sh / n], "share_chosen": [1.0]},
                       schema=rows.schema)
    return pl.concat([rows, own])


def switchhit_comparison(engine: Engine, decisions: pl.DataFrame, members: pl.DataFrame,
                         techniques: list[str], *, with_metrics: bool = True) -> tuple[pl.DataFrame, str]:
    """SwitchHit vs each member: n_correct and accuracy with its Wilson interval, with
    `with_metrics` AUC-PR/EP (members with their top-1 score, SwitchHit with its posterior as
    score), and McNemar (first = switchhit, second = the member; the members are one Holm
    family); plus the one-line verdict of `verdict`."""
    long = scored_outcomes(decisions, members)
    n = decisions.height
    if with_metrics:
        from .metrics import system_metrics

        metrics = system_metrics(engine, long).select("system", "n_queries", "n_correct", "accuracy", "auc_pr", "ep")
    else:
        metrics = long.group_by("system").agg(pl.len().alias("n_queries"),
                                              pl.col("correct").sum().cast(pl.Int64).alias("n_correct")).with_columns(
            (pl.col("n_correct") / n).alias("accuracy"))
    metrics = with_wilson(metrics)
    # counts in SQL: each member against switchhit, turned round so that first = switchhit
    counts = reference_counts(engine, long, SYSTEM, techniques)
    tests = with_significance(counts.select(pl.col("first").alias("system"),
                                            pl.col("n_second_only").alias("n_first_only"),
                                            pl.col("n_first_only").alias("n_second_only")), p_name="p_value")
    order = pl.DataFrame({"system": [*techniques, SYSTEM], "_pos": list(range(len(techniques) + 1))})
    table = (order.join(metrics, on="system", how="left").join(tests, on="system", how="left").sort("_pos")
             .drop("_pos", "n_queries"))
    return table, verdict(table, techniques)


def scored_outcomes(decisions: pl.DataFrame, members: pl.DataFrame) -> pl.DataFrame:
    """(system, query_id, correct, score): members with their top-1 score, SwitchHit with its posterior."""
    sh = decisions.select(pl.lit(SYSTEM).alias("system"), "query_id", "correct", pl.col("posterior").alias("score"))
    return pl.concat([members.select(sh.columns).with_columns(pl.col("query_id").cast(sh["query_id"].dtype)), sh])


def switchhit_pr_curve(engine: Engine, decisions: pl.DataFrame, members: pl.DataFrame) -> pl.DataFrame:
    """PR curve points (docs/methods.md §1) of SwitchHit (posterior as score) and of each member."""
    from .metrics import pr_curve_points

    return pr_curve_points(engine, scored_outcomes(decisions, members))


def verdict(table: pl.DataFrame, techniques: list[str]) -> str:
    """'SwitchHit beat its best member X by N queries (Z = .., p = .., p_holm = ..: significant)'
    or 'did not beat ...'; "significant" only when p_holm (over the members) is below 0.05."""
    members = table.filter(pl.col("system").is_in(techniques)).with_columns(
        pl.col("system").replace_strict({t: i for i, t in enumerate(techniques)}).alias("_pos"))
    best = members.sort(["n_correct", "_pos"], descending=[True, False]).row(0, named=True)
    sh = table.filter(pl.col("system") == SYSTEM).row(0, named=True)
    gain = int(sh["n_correct"]) - int(best["n_correct"])
    stats = (f"Z = {best['z']:.2f}, p = {best['p_value']:.3g}, p_holm = {best['p_holm']:.3g} over "
             f"{len(techniques)} members: the difference is {'significant' if best['significant'] else 'not significant'}")
    if gain > 0:
        return f"SwitchHit beat its best member {best['system']} by {gain} queries ({stats})"
    if gain == 0:
        return f"SwitchHit did not beat its best member {best['system']}: tied at {sh['n_correct']} queries ({stats})"
    return f"SwitchHit did not beat its best member {best['system']}: {-gain} queries fewer ({stats})"


def combination_runs(techniques: list[str], size: int) -> list[list[str]]:
    """Every `size`-combination of `techniques` (input order), each member as primary in turn,
    the others after it in input order: C(n, size) * size ordered lists."""
    if size < 2:
        raise VprError(f"--all-combinations needs a size >= 2, got {size}")
    if size > len(techniques):
        raise VprError(f"--all-combinations {size} needs at least {size} techniques, got {len(techniques)}")
    return [[p, *[t for t in combo if t != p]] for combo in itertools.combinations(techniques, size) for p in combo]


def switchhit_combinations(engine: Engine, dataset: str, techniques: list[str], size: int,
                           config: SwitchHitConfig) -> tuple[pl.DataFrame, pl.DataFrame]:
    """Every combination of `size` techniques, each member as primary: (ranking, decisions).

    The evidence is fitted once per technique and fold and shared; all runs are decided
    together. The ranking has one row per run, by accuracy gain over the run's best member
    (descending; ties in run order), with McNemar of SwitchHit vs that member; the runs are
    one Holm family (`significant` = p_holm < 0.05)."""
    techniques = check_techniques(techniques, minimum=2)
    lists = combination_runs(techniques, size)
    prepared = prepare(engine, dataset, techniques, config)
    runs = runs_frame(lists)
    decisions = decide(prepared, runs, config)
    alone = {t: int(prepared.correct[i].sum()) for i, t in enumerate(prepared.techniques)}
    # each run's best member: the most queries right alone, ties to the earlier in the run
    best = [max(run, key=lambda t, run=run: (alone[t], -run.index(t))) for run in lists]  # type: ignore[misc]
    names = pl.DataFrame({"run": list(range(len(lists))), "primary": [r[0] for r in lists],
                          "techniques": [",".join(r) for r in lists], "best_member": best,
                          "best_member_n_correct": [alone[t] for t in best]},
                         schema_overrides={"run": pl.Int32, "best_member_n_correct": pl.Int64})
    # McNemar's counts in SQL (significance/discordant_counts): SwitchHit of each run against its best member
    system = pl.format("switchhit:{}", "run").alias("system")
    long = pl.concat([decisions.select(system, "query_id", "correct"),
                      prepared.queries.select(pl.col("technique").cast(pl.String).alias("system"), "query_id",
                                              "correct")], how="vertical_relaxed")
    counts = discordant_counts(engine, long, names.select(system.alias("first"), pl.col("best_member").alias("second")))
    per_run = (decisions.group_by("run").agg(
        pl.len().alias("n_queries"),
        pl.col("correct").sum().cast(pl.Int64).alias("n_correct"),
        (pl.col("n_switches") > 0).mean().alias("share_switched"),
        pl.col("techniques_run").mean().alias("mean_techniques_run"),
    ).sort("run").join(names.select("run", "best_member", "best_member_n_correct"), on="run")
               .with_columns(counts["n_first_only"], counts["n_second_only"]))
    per_run = with_significance(per_run, p_name="p_value")
    ranking = (names.select("run", "primary", "techniques").join(per_run, on="run")
               .with_columns((pl.col("n_correct") - pl.col("best_member_n_correct")).alias("gain_queries"),
                             (pl.col("n_correct") / pl.col("n_queries")).alias("accuracy"),
                             (pl.col("best_member_n_correct") / pl.col("n_queries")).alias("best_member_accuracy"))
               .with_columns((pl.col("accuracy") - pl.col("best_member_accuracy")).alias("accuracy_gain"))
               .sort(["gain_queries", "run"], descending=[True, False])
               .with_row_index("rank", offset=1)
               .pipe(with_wilson)
               .select("rank", "techniques", "primary", "n_queries", "n_correct", "accuracy", "accuracy_low",
                       "accuracy_high", "best_member", "best_member_n_correct", "best_member_accuracy",
                       "gain_queries", "accuracy_gain", "n_first_only", "n_second_only", "z", "p_value", "p_holm",
                       "significant", "z_significant", "share_switched", "mean_techniques_run"))
    combos = names.select("run", pl.col("techniques").str.replace_all(",", "+").alias("combination"))
    return ranking, decisions.join(combos, on="run").drop("run")


def run_id(techniques: list[str], config: Settings, prefix: str | None = None) -> str:
    """A stable id for a run's partition: the technique list (or `prefix`) and a config hash."""
    digest = hashlib.sha1(json.dumps(config.as_dict(), sort_keys=True).encode()).hexdigest()[:8]
    return f"{prefix or '+'.join(techniques)}-{digest}"


def save_decisions(lake: Lake, dataset: str, decisions: pl.DataFrame, techniques: list[str],
                   config: SwitchHitConfig, *, run: str, wait: bool = True, extra: Sequence[Result] = ()) -> None:
    """Write decisions (with a `combination` column, or one run's) and the run's settings, and
    the `extra` result partitions (what else the run stores), in one transaction."""
    if "combination" not in decisions.columns:
        decisions = decisions.with_columns(pl.lit("+".join(techniques)).alias("combination"))
    rows = decisions.with_columns(pl.lit(dataset).alias("dataset"), pl.lit(run).alias("run"))
    meta = pl.DataFrame({"dataset": [dataset], "run": [run], "techniques": [techniques],
                         "config": [json.dumps(config.as_dict(), sort_keys=True)],
                         "created_at": [datetime.now(UTC)]})
    keys = {"dataset": dataset, "run": run}
    write_results(lake, [  # one transaction: a run's decisions never without its settings
        ("switchhit_decisions", rows.select(
            "dataset", "run", "combination", "query_id", "fold", "path", "n_switches", "chosen", "top1_ref_id",
            "posterior", "correct", "techniques_run"), keys),
        ("switchhit_runs", meta, keys),
        *extra,
    ], wait=wait)
