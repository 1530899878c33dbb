"""SwitchHit (docs/methods.md §4, thesis chapter 4): start with the primary, switch while unsure.

For a test query: current = primary; accept its match if its posterior (docs/methods.md §3, from a model
trained on the other folds) exceeds theta; otherwise switch to the best untried technique,
ranked by the query-level complementarity P(C_AB) with A = primary (variant: A = current) or,
in the `dataset` ranking variant, by the training folds' dataset-level C_BA; repeat; if no
technique exceeds theta, answer with the tried one of highest posterior (ties: input order).
`order="sequential"` is the thesis's Algorithm 1 (SwitchFuse units): try in list order.

The decision logic is set-based: one polars operation per switch step over every query of
every run (a run is one ordered technique list), so many combinations are decided at once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..settings.analyses import ORDERS as ORDERS
from ..settings.analyses import RANKINGS as RANKINGS
from ..settings.analyses import REFERENCES as REFERENCES
from ..settings.analyses import SwitchHitSettings
from .evidence import cross_validation_split, evidence_values, fit_evidence, safe_ratio
from .folds import fold_frame

SwitchHitConfig = SwitchHitSettings  # every docs/methods.md §3-4 setting, declared in vpr_analytics/settings/
DECISION_COLUMNS = ["query_id", "fold", "path", "n_switches", "chosen", "top1_ref_id", "posterior", "correct",
                    "techniques_run"]


@dataclass
class Prepared:
    """Per-technique evidence of every query under cross-validation, computed once and shared
    by every run: `queries` (technique, query_id, fold, posterior, top1_ref_id, correct,
    likelihoods), and the ranking keys the config needs."""

    queries: pl.DataFrame
    pair_keys: pl.DataFrame | None  # query_id, reference, technique, key  (ranking "query")
    dataset_keys: pl.DataFrame | None  # fold, reference, technique, key    (ranking "dataset")
    technique_type: pl.Enum  # technique ids as an enum: joins and sorts on small integers


def check_techniques(techniques: list[str], *, minimum: int = 1) -> list[str]:
    techniques = list(techniques)
    if len(techniques) < minimum:
        raise VprError(f"SwitchHit needs at least {minimum} technique(s), got {len(techniques)}: "
                       f"{', '.join(techniques) or 'none'}")
    dup = sorted({t for t in techniques if techniques.count(t) > 1})
    if dup:
        raise VprError(f"technique(s) {', '.join(dup)} listed more than once")
    return techniques


def prepare(engine: Engine, dataset: str, techniques: list[str], config: SwitchHitConfig) -> Prepared:
    """Folds, then the docs/methods.md §3 evidence of every technique (each query from the model trained on
    the other folds), then the ranking keys: computed once for any number of runs."""
    config.validate()
    techniques = check_techniques(techniques)
    values = evidence_values(engine, dataset, techniques, config.evidence)
    ids = values["query_id"].unique().sort().to_numpy()
    folds = fold_frame(ids, int(config.folds), config.fold_order, int(config.seed))
    training, test = cross_validation_split(folds)
    model = fit_evidence(engine, dataset, techniques, config.evidence_config(), training, test)
    queries = model.queries.rename({"model": "fold"})
    return ranking_keys(engine, queries, config)


def ranking_keys(engine: Engine, queries: pl.DataFrame, config: SwitchHitConfig) -> Prepared:
    """The ranking keys `config` needs, from the per-query evidence: P(C_AB) per query and
    ordered pair (ratio by `safe_ratio`), or the training folds' C_BA (needs the views
    evidence_values and evidence_training that `fit_evidence` registered)."""
    enum = pl.Enum(sorted(queries["technique"].unique().to_list()))
    as_enum = [pl.col("reference").cast(enum), pl.col("technique").cast(enum)]
    pair_keys = dataset_keys = None
    if config.order == "complementarity" and config.ranking == "query":
        engine.register("switching_query_evidence", queries)
        pair_keys = engine.sql("switching/query_complementarity").select(
            "query_id", *as_enum, safe_ratio(pl.col("numerator"), pl.col("denominator")).alias("key"))
    elif config.order == "complementarity":
        dataset_keys = engine.sql("switching/dataset_complementarity").select(
            pl.col("model").alias("fold"), *as_enum, pl.col("complementarity").alias("key"))
    return Prepared(queries=queries.with_columns(pl.col("technique").cast(enum)), pair_keys=pair_keys,
                    dataset_keys=dataset_keys, technique_type=enum)


def runs_frame(runs: list[list[str]]) -> pl.DataFrame:
    """(run, technique, pos, primary) for ordered technique lists; run = index in `runs`."""
    rows = [(r, t, p, techs[0]) for r, techs in enumerate(runs) for p, t in enumerate(check_techniques(techs))]
    return pl.DataFrame(rows, schema={"run": pl.Int32, "technique": pl.String, "pos": pl.Int32, "primary": pl.String},
                        orient="row")


def _with_key(cand: pl.DataFrame, prepared: Prepared, config: SwitchHitConfig) -> pl.DataFrame:
    """Ranking key of each candidate (larger = try first; null, e.g. C_BA of a reference that
    is never wrong, ranks last: -inf, which no real key reaches); ties are broken by pos."""
    if config.order == "sequential":
        return cand.with_columns((-pl.col("pos")).cast(pl.Float64).alias("key"))
    ref = "primary" if config.reference == "primary" else "current"
    if prepared.pair_keys is not None:
        keyed = cand.join(prepared.pair_keys, left_on=["query_id", ref, "technique"],
                          right_on=["query_id", "reference", "technique"], how="left")
    else:
        assert prepared.dataset_keys is not None
        keyed = cand.join(prepared.dataset_keys, left_on=["fold", ref, "technique"],
                          right_on=["fold", "reference", "technique"], how="left")
    return keyed.with_columns(pl.col("key").fill_null(-math.inf))


def _step_in_group(sorted_groups: pl.Series) -> pl.Series:
    """0-based position of each row within its run of equal group ids (the frame is sorted by them)."""
    g = sorted_groups.to_numpy()
    return pl.Series("step", np.arange(g.size) - np.searchsorted(g, g, side="left"), dtype=pl.Int32)


def _static_tried(long: pl.DataFrame, prepared: Prepared, config: SwitchHitConfig) -> pl.DataFrame:
    """Tried techniques when the order of alternatives is fixed per query (ranking against the
    primary, or sequential): rank every member once, primary first, then stop at the first
    posterior > theta. One sort over all runs and queries."""
    theta = float(config.threshold)
    # the primary's key is +inf: ties are broken by pos, and the primary's pos is 0
    ranked = (_with_key(long, prepared, config)
              .with_columns(pl.when(pl.col("pos") == 0).then(math.inf).otherwise(pl.col("key")).alias("key"))
              .sort(["g", "key", "pos"], descending=[False, True, False]))
    ranked = ranked.with_columns(_step_in_group(ranked["g"]))
    accept = ranked.filter(pl.col("posterior") > theta).group_by("g").agg(pl.col("step").min().alias("accept"))
    return (ranked.join(accept, on="g", how="left")
            .filter(pl.col("accept").is_null() | (pl.col("step") <= pl.col("accept")))
            .select("g", "technique", "step", pl.col("accept").is_not_null().alias("decided")))


def _dynamic_tried(long: pl.DataFrame, prepared: Prepared, config: SwitchHitConfig) -> pl.DataFrame:
    """Tried techniques when the ranking depends on the current technique (reference
    "current"): one set-based step per switch, over every undecided (run, query)."""
    theta = float(config.threshold)
    first = long.filter(pl.col("pos") == 0)
    tried = first.select("g", "technique", pl.lit(0, dtype=pl.Int32).alias("step"))
    state = first.select("g", pl.col("technique").alias("current"), (pl.col("posterior") > theta).alias("decided"))
    n_max = len(long.select("pos").unique())
    for step in range(1, n_max):
        open_ = state.filter(~pl.col("decided")).select("g", "current")
        if open_.height == 0:
            break
        cand = long.join(open_, on="g").join(tried.select("g", "technique"), on=["g", "technique"], how="anti")
        if cand.height == 0:
            break
        best = (_with_key(cand, prepared, config)
                .sort(["g", "key", "pos"], descending=[False, True, False])
                .unique("g", keep="first", maintain_order=True))
        tried = pl.concat([tried, best.select("g", "technique", pl.lit(step, dtype=pl.Int32).alias("step"))])
        state = (state.join(best.select("g", pl.col("technique").alias("new"), pl.col("posterior").alias("new_p")),
                            on="g", how="left")
                 .with_columns(pl.coalesce("new", "current").alias("current"),
                               (pl.col("decided") | (pl.col("new_p") > theta).fill_null(False)).alias("decided"))
                 .drop("new", "new_p"))
    return tried.join(state.select("g", "decided"), on="g")


def decide(prepared: Prepared, runs: pl.DataFrame, config: SwitchHitConfig) -> pl.DataFrame:
    """Decisions of every run (frame from `runs_frame`) for every query: one row per (run, query).

    Rows are grouped by g = (run, query); a query not accepted anywhere has tried every member,
    so its fallback is the member of highest posterior (ties: lowest pos = input order)."""
    stride = int(prepared.queries.select(pl.col("query_id").max()).item() or 0) + 1
    runs = runs.with_columns(pl.col("technique").cast(prepared.technique_type),
                             pl.col("primary").cast(prepared.technique_type))
    long = (runs.join(prepared.queries.select("technique", "query_id", "fold", "posterior", "top1_ref_id", "correct"),
                      on="technique")
            .with_columns((pl.col("run").cast(pl.Int64) * stride + pl.col("query_id")).alias("g"))
            .sort(["g", "pos"]))
    dynamic = config.order == "complementarity" and config.reference == "current"
    tried = (_dynamic_tried if dynamic else _static_tried)(long, prepared, config).sort(["g", "step"])
    summary = tried.group_by("g", maintain_order=True).agg(
        pl.col("technique").cast(pl.String).alias("path"), pl.col("decided").first(),
        pl.col("technique").last().alias("last"))
    highest = long.group_by("g").agg(pl.col("technique").get(pl.col("posterior").arg_max()).alias("highest"))
    sizes = runs.group_by("run").agg(pl.len().cast(pl.Int32).alias("n_members"))
    ranked_by_query = config.order == "complementarity" and config.ranking == "query"
    run_cost = pl.col("n_members") if ranked_by_query else pl.col("path").list.len()
    out = (summary.join(highest, on="g")
           .with_columns(pl.when(pl.col("decided")).then("last").otherwise("highest").alias("chosen"),
                         (pl.col("path").list.len() - 1).cast(pl.Int32).alias("n_switches"))
           .join(long.select("g", "run", "query_id", pl.col("technique").alias("chosen"), "fold", "top1_ref_id",
                             "posterior", "correct"), on=["g", "chosen"])
           .join(sizes, on="run")
           .with_columns(pl.when(pl.col("n_switches") == 0).then(1).otherwise(run_cost).cast(pl.Int32)
                         .alias("techniques_run")))
    return out.with_columns(pl.col("chosen").cast(pl.String)).select("run", *DECISION_COLUMNS).sort(["run", "query_id"])


def switchhit_decisions(engine: Engine, dataset: str, techniques: list[str], config: SwitchHitConfig) -> pl.DataFrame:
    """SwitchHit over the ordered `techniques` (first = primary): one row per query with
    query_id, fold, path (list[str]), n_switches, chosen, top1_ref_id, posterior, correct,
    techniques_run (docs/methods.md §4). A single technique is allowed here and equals that technique."""
    techniques = check_techniques(techniques)
    prepared = prepare(engine, dataset, techniques, config)
    return decide(prepared, runs_frame([techniques]), config).drop("run")
