"""Metrics of docs/methods.md §1: accuracy, R@N, the PR curve, AUC-PR, PR0, RP100, EP, F1max, mAP.

Every statistic is a SQL file under sql/metrics/. The PR statistics read one shape, the
input `scored_outcomes(system, query_id, correct, score)`: an ensemble's frame as given, or
a dataset's techniques mapped into it by the step `metrics/technique_outcomes` (system =
technique, score = top-1 score). So techniques and ensembles (SwitchHit, fusion, voting) are
measured by the same SQL. `technique_metrics` is one pipeline (sqlpipeline): the outcomes,
their PR curve, its summary, R@N and mAP as steps, three result queries.

Edge rule, one for the whole family: a ratio whose denominator is zero (or unknown) is
NULL in SQL (`x / NULLIF(d, 0)`) and becomes NaN here, with an `UndefinedMetricWarning`
naming the system and the metric (`undefined_to_nan`). Nothing raises on such input.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..settings.analyses import RECALL_BASES as RECALL_BASES
from ..settings.analyses import MetricsSettings
from ..sqlpipeline import Pipeline

DEFAULT_NS = (1, 5, 10, 20)
OUTCOME_STEP = "scored_outcomes"  # the input name of metrics/pr_curve and metrics/pr_summary
CURVE_STEP = "system_pr_curve"
SYSTEM_COLUMNS = ["system", "n_queries", "n_correct", "accuracy", "auc_pr", "pr0", "rp100", "ep", "f1_max"]
CURVE_COLUMNS = ["system", "threshold", "precision", "recall"]
TECHNIQUE_COLUMNS = ["technique", "n_queries", "accuracy", "r_at_5", "r_at_10", "r_at_20",
                     "auc_pr", "pr0", "rp100", "ep", "f1_max", "map"]


class UndefinedMetricWarning(RuntimeWarning):
    """A metric is undefined (0/0) for some system; its value is NaN."""


def undefined_to_nan(frame: pl.DataFrame, key: str, columns: Sequence[str], *, context: str = "") -> pl.DataFrame:
    """The family's one edge rule: NULL metric values (zero denominators) become NaN, with a warning.

    One warning per metric column lists the systems (values of `key`) concerned.
    """
    for col in columns:
        missing = frame.filter(pl.col(col).is_null() | pl.col(col).is_nan())[key].unique(maintain_order=True)
        if missing.len():
            names = ", ".join(str(v) for v in missing.to_list()[:10]) + (", ..." if missing.len() > 10 else "")
            warnings.warn(f"{col} is undefined (NaN){' ' + context if context else ''} for {names}: "
                          f"{_WHY.get(col, 'zero denominator')}", UndefinedMetricWarning, stacklevel=3)
    return frame.with_columns(pl.col(c).cast(pl.Float64).fill_null(math.nan) for c in columns)


_WHY = {
    "recall": "no correct query to divide by (recall base 'all') or no query with GT",
    "auc_pr": "recall is undefined: no correct query (recall base 'all') or no query with GT",
    "f1_max": "recall is undefined: no correct query (recall base 'all') or no query with GT",
    "map": "no query with non-empty ground truth",
}


def check_recall_base(recall_base: str) -> None:
    if recall_base not in RECALL_BASES:
        raise VprError(f"unknown recall base {recall_base!r}; choose one of {', '.join(RECALL_BASES)}")


def _checked_outcomes(outcomes: pl.DataFrame) -> pl.DataFrame:
    """The frame reduced to (system, query_id, correct, score), typed, after checks."""
    need = ["system", "query_id", "correct", "score"]
    missing = [c for c in need if c not in outcomes.columns]
    if missing:
        raise VprError(f"system outcomes: columns missing {missing} (need {', '.join(need)})")
    try:
        frame = outcomes.select(
            pl.col("system").cast(pl.String), pl.col("query_id").cast(pl.Int64),
            pl.col("correct").cast(pl.Boolean), pl.col("score").cast(pl.Float64),
        )
    except pl.exceptions.PolarsError as exc:
        raise VprError(f"system outcomes: cannot read columns as (str, int, bool, float): {exc}") from None
    nulls = [c for c in need if frame[c].null_count()]
    if nulls:
        raise VprError(f"system outcomes: null values in column(s) {nulls}")
    bad = frame.filter(~pl.col("score").is_finite())
    if bad.height:
        row = bad.row(0, named=True)
        raise VprError(f"system outcomes: column score has {bad.height} NaN or infinite value(s), "
                       f"e.g. system {row['system']} query {row['query_id']}: {row['score']}")
    dup = frame.filter(pl.struct("system", "query_id").is_duplicated())
    if dup.height:
        row = dup.row(0, named=True)
        raise VprError(f"system outcomes: query {row['query_id']} appears more than once for system {row['system']}")
    return frame


def _check_n_with_gt(frame: pl.DataFrame, recall_base: str, n_with_gt: int | None) -> None:
    check_recall_base(recall_base)
    if recall_base == "queries":
        if n_with_gt is None:
            raise VprError("recall base 'queries' needs n_with_gt (the number of queries with non-empty GT)")
        most = frame.group_by("system").agg(pl.col("correct").sum().alias("n")).sort("n", descending=True)
        if most.height and most["n"][0] > n_with_gt:
            raise VprError(f"n_with_gt {n_with_gt} is less than the {most['n'][0]} correct queries "
                           f"of system {most['system'][0]}")


def add_pr_steps(p: Pipeline, recall_base: str, n_with_gt: int | None) -> tuple[str, str]:
    """The PR curve and its summary as steps of `p`, over its step `scored_outcomes`; their names."""
    p.step(CURVE_STEP, "metrics/pr_curve", recall_base=recall_base, n_with_gt=n_with_gt)
    p.step("pr_summary", "metrics/pr_summary")
    return CURVE_STEP, "pr_summary"


def pr_curve_points(engine: Engine, outcomes: pl.DataFrame, *, recall_base: str = MetricsSettings.recall_base,
                    n_with_gt: int | None = None) -> pl.DataFrame:
    """The PR curve of each system: columns system, threshold, precision, recall.

    `outcomes` has columns system, query_id, correct, score (larger = more confident).
    Points come in sklearn's order (threshold ascending), the final point (threshold
    null, recall 0, precision 1) last. Recall is NaN (with a warning) when undefined.
    """
    frame = _checked_outcomes(outcomes)
    _check_n_with_gt(frame, recall_base, n_with_gt)
    curve = engine.sql("metrics/pr_curve", inputs={OUTCOME_STEP: frame}, recall_base=recall_base,
                       n_with_gt=n_with_gt).select(CURVE_COLUMNS)
    return undefined_to_nan(curve, "system", ["recall"], context="on the PR curve")


def system_metrics(engine: Engine, outcomes: pl.DataFrame, *, recall_base: str = MetricsSettings.recall_base,
                   n_with_gt: int | None = None) -> pl.DataFrame:
    """Accuracy and the PR metrics of docs/methods.md §1, one row per system (sorted by system).

    Columns: system, n_queries, n_correct, accuracy, auc_pr, pr0, rp100, ep, f1_max.
    `recall_base="queries"` divides TP by `n_with_gt` (queries with non-empty GT) instead
    of by the system's correct queries. Undefined values are NaN, with a warning.
    """
    frame = _checked_outcomes(outcomes)
    _check_n_with_gt(frame, recall_base, n_with_gt)
    with engine.pipeline("system_metrics") as p:
        p.frame(OUTCOME_STEP, frame)
        _, summary_step = add_pr_steps(p, recall_base, n_with_gt)
        summary = p.fetch_one(summary_step).select(SYSTEM_COLUMNS)
    return undefined_to_nan(summary, "system", SYSTEM_COLUMNS[3:])


def queries_with_gt(engine: Engine, dataset: str) -> int:
    """The number of queries of `dataset` with non-empty GT (recall base 'queries')."""
    return int(engine.sql("metrics/queries_with_gt", dataset=dataset)["n_with_gt"][0])


def technique_accuracy(engine: Engine, dataset: str) -> pl.DataFrame:
    """technique, n_correct, n_queries, accuracy of every technique of `dataset` (SQL metrics/accuracy)."""
    return engine.sql("metrics/accuracy", dataset=dataset)


def technique_outcomes(engine: Engine, dataset: str, techniques: Sequence[str] | None = None) -> pl.DataFrame:
    """The outcomes of `dataset`'s techniques as (system, query_id, correct, score).

    Raises VprError when the dataset has no outcomes or a technique asked for is absent.
    """
    return alone_outcomes(engine, dataset, techniques).select("system", "query_id", "correct", "score")


def alone_outcomes(engine: Engine, dataset: str, techniques: Sequence[str] | None = None) -> pl.DataFrame:
    """Each technique alone as a system: system, query_id, correct, score (top-1 score),
    match_ref_id (top-1 match), cost (1); SQL metrics/technique_outcomes, techniques checked."""
    names = _techniques(engine, dataset, techniques)
    with engine.pipeline("alone") as p:
        results = add_outcome_steps(p, dataset)
        return p.fetch_one(p.step("alone", "metrics/technique_outcomes", inputs={"technique_results": results},
                                  techniques=names))


RESULTS_STEP = "technique_results"  # the outcomes as a step, the input of technique_outcomes and recall_at_n


def add_rank_steps(p: Pipeline, dataset: str) -> str:
    """The ranks of every stored GT ref (metrics/gt_ranks, one pass over the scores) as steps
    gt_scores and gt_ranks of `p` (added once); the name of the second."""
    if not p.has("gt_ranks"):
        p.step("gt_scores", "metrics/gt_scores", dataset=dataset)
        p.step("gt_ranks", "metrics/gt_ranks", dataset=dataset)
    return "gt_ranks"


def add_outcome_steps(p: Pipeline, dataset: str, *, from_scores: bool = False) -> str:
    """The dataset's outcomes as the step technique_results of `p`: as ingest stored them
    (outcomes/stored), or with `from_scores` recomputed from the stored scores (outcomes/outcomes
    over metrics/list_tops and metrics/gt_ranks, whose pass mAP shares)."""
    if from_scores:
        add_rank_steps(p, dataset)
        p.step("list_tops", "metrics/list_tops", dataset=dataset)
        return p.step(RESULTS_STEP, "outcomes/outcomes", dataset=dataset)
    return p.step(RESULTS_STEP, "outcomes/stored", dataset=dataset)


def outcomes_from_scores(engine: Engine, dataset: str) -> pl.DataFrame:
    """The outcomes table's rows of `dataset` recomputed from its stored scores (SQL
    outcomes/outcomes; full storage gives what ingest stored, which `vpr lake check` compares)."""
    with engine.pipeline("outcomes") as p:
        return p.fetch_one(add_outcome_steps(p, dataset, from_scores=True))


def _techniques(engine: Engine, dataset: str, techniques: Sequence[str] | None) -> list[str]:
    """`techniques` (default: all of the dataset's with outcomes), each checked to have outcomes."""
    known = engine.query("SELECT DISTINCT technique FROM outcomes WHERE dataset = $dataset ORDER BY technique",
                         {"dataset": dataset})["technique"].to_list()
    if not known:
        raise VprError(f"no outcomes for dataset {dataset!r} in the lake (ingest it first)")
    if not techniques:
        return known
    unknown = [t for t in techniques if t not in known]
    if unknown:
        raise VprError(f"dataset {dataset} has no technique {unknown[0]!r}; it has: {', '.join(known)}")
    return list(dict.fromkeys(techniques))


def _check_full_storage(engine: Engine, dataset: str, techniques: list[str]) -> None:
    truncated = engine.query("SELECT DISTINCT technique FROM score_stats WHERE dataset = $d AND n_stored < n_refs "
                             "ORDER BY technique", {"d": dataset})["technique"].to_list()
    truncated = [t for t in truncated if t in techniques]
    if truncated:
        raise VprError(f"outcomes from the stored scores need full storage; {', '.join(truncated)} of dataset "
                       f"{dataset} keep only their top-K refs (their stored outcomes come from the full matrices)")


def _cutoffs(ns: Sequence[int]) -> pl.DataFrame:
    bad = [n for n in ns if int(n) < 1]
    if bad:
        raise VprError(f"R@N needs N >= 1, got {bad[0]}")
    return pl.DataFrame({"n": [int(n) for n in dict.fromkeys(ns)]}, schema={"n": pl.Int32})


def recall_at_n(engine: Engine, dataset: str, ns: Sequence[int] = DEFAULT_NS) -> pl.DataFrame:
    """R@N of every technique of `dataset`, long: technique, n, n_queries, n_hit, recall."""
    with engine.pipeline("recall") as p:
        add_outcome_steps(p, dataset)
        p.frame("recall_cutoffs", _cutoffs(ns))
        return p.fetch_one(p.step("recall", "metrics/recall_at_n"))


def mean_average_precision(engine: Engine, dataset: str) -> pl.DataFrame:
    """mAP of every technique of `dataset`: technique, n_queries_with_gt, map, map_upper, n_queries_bounded.

    Under top-K storage `map` is the mAP of the stored lists, a lower bound of the full
    list's, and `map_upper` an upper bound; they are equal (and exact) when
    n_queries_bounded = 0, as always with full storage (sql/metrics/average_precision.sql).
    """
    with engine.pipeline("map") as p:
        add_rank_steps(p, dataset)
        return p.fetch_one(p.step("map", "metrics/average_precision", dataset=dataset))


class TopKBoundWarning(UserWarning):
    """A value is a bound, not exact, because `scores` holds only each query's top K refs."""


def warn_map_bounds(maps: pl.DataFrame, dataset: str) -> None:
    """One TopKBoundWarning naming the techniques whose mAP is a lower bound (top-K storage)."""
    bounded = maps.filter(pl.col("n_queries_bounded") > 0).sort("technique")
    if bounded.height:
        parts = [f"{r['technique']} (map {r['map']:.4f} <= mAP <= {r['map_upper']:.4f}, "
                 f"{r['n_queries_bounded']} of {r['n_queries_with_gt']} queries with GT refs left out)"
                 for r in bounded.iter_rows(named=True)]
        warnings.warn(f"dataset {dataset}: top-K storage: map is the stored lists' mAP, a lower bound, for "
                      + "; ".join(parts), TopKBoundWarning, stacklevel=3)


def technique_metrics(engine: Engine, dataset: str, techniques: Sequence[str] | None = None,
                      recall_base: str = MetricsSettings.recall_base, ns: Sequence[int] = DEFAULT_NS, *,
                      from_scores: bool = False) -> pl.DataFrame:
    """One row per technique of `dataset` (sorted): the metrics of docs/methods.md §1.

    Columns technique, n_queries, accuracy, then r_at_N for each N in `ns` other than 1
    (R@1 is the accuracy), auc_pr, pr0, rp100, ep, f1_max, map. With the default `ns` these
    are exactly TECHNIQUE_COLUMNS. R@N always divides by all queries (see
    sql/metrics/recall_at_n.sql); `recall_base` selects the PR recall denominator.
    Under top-K storage everything but mAP is exact (outcomes, hence R@N for every N, come
    from the full matrix at ingest); mAP is a lower bound, with a TopKBoundWarning.

    One pipeline: the technique outcomes, PR curve and summary, R@N and mAP are its steps.
    `from_scores` recomputes the outcomes from the stored scores instead of reading the outcomes
    table (full storage only: the same values), sharing mAP's one pass over the scores.
    """
    check_recall_base(recall_base)
    names = _techniques(engine, dataset, techniques)
    if from_scores:
        _check_full_storage(engine, dataset, names)
    n_with_gt = queries_with_gt(engine, dataset) if recall_base == "queries" else None
    cut = [int(n) for n in ns if int(n) != 1]
    with engine.pipeline("technique_metrics") as p:
        add_rank_steps(p, dataset)
        results = add_outcome_steps(p, dataset, from_scores=from_scores)
        p.step(OUTCOME_STEP, "metrics/technique_outcomes", inputs={"technique_results": results}, techniques=names)
        _, summary_step = add_pr_steps(p, recall_base, n_with_gt)
        steps = [summary_step, "map"]
        p.step("map", "metrics/average_precision", dataset=dataset)
        if cut:
            p.frame("recall_cutoffs", _cutoffs(cut))
            p.step("recall", "metrics/recall_at_n")
            steps.append("recall")
        fetched = p.fetch(*steps)
    summary, maps = fetched[0], fetched[1].filter(pl.col("technique").is_in(names))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UndefinedMetricWarning)
        summary = undefined_to_nan(summary.select(SYSTEM_COLUMNS), "system", SYSTEM_COLUMNS[3:])
    for w in caught:
        warnings.warn(f"dataset {dataset}: {w.message}", UndefinedMetricWarning, stacklevel=2)
    r_cols = [f"r_at_{n}" for n in dict.fromkeys(cut)]
    frame = summary.rename({"system": "technique"}).drop("n_correct")
    if cut:
        wide = (fetched[2].select("technique", pl.format("r_at_{}", "n").alias("col"), "recall")
                .pivot(on="col", index="technique", values="recall"))
        frame = frame.join(wide, on="technique", how="left")
    warn_map_bounds(maps, dataset)
    frame = frame.join(maps.select("technique", "map"), on="technique", how="left")
    columns = ["technique", "n_queries", "accuracy", *r_cols, "auc_pr", "pr0", "rp100", "ep", "f1_max", "map"]
    frame = frame.select(columns).sort("technique")
    return undefined_to_nan(frame, "technique", [*r_cols, "map"], context=f"on dataset {dataset}")
