"""How well each confidence estimator predicts whether a technique's top-1 match is correct
(docs/methods.md §12): AUC-PR and AUROC of the raw estimator, and ECE and the Brier score of
its cross-validated calibration (analytics/calibration.py).

The statistics are SQL (metrics/pr_curve + metrics/pr_summary for AUC-PR, confidence/auroc,
confidence/reliability, confidence/calibration_error); systems are `technique|estimator`.
"""

from __future__ import annotations

from dataclasses import dataclass

import polars as pl

from ..engine import Engine
from ..settings.analyses import EVIDENCES, ConfidenceSettings
from .calibration import calibrated
from .evidence import cross_validation_split, evidence_queries
from .folds import fold_frame
from .metrics import system_metrics

ECE_BINS = 10  # docs/methods.md §12: ECE over 10 equal-width bins of p
SEPARATOR = "|"
CONFIDENCE_COLUMNS = ["technique", "estimator", "calibration", "n_queries", "n_correct", "auc_pr", "auroc", "ece",
                      "brier"]
RELIABILITY_COLUMNS = ["technique", "estimator", "calibration", "bin", "p_lower", "p_upper", "n_bin", "mean_p",
                       "accuracy"]


@dataclass
class Confidence:
    """`table`: one row per technique and estimator (CONFIDENCE_COLUMNS); `reliability`: the
    non-empty bins of each calibration (RELIABILITY_COLUMNS); `queries`: the calibrated p of every
    technique, estimator and query (technique, estimator, query_id, fold, value, p, correct)."""

    table: pl.DataFrame
    reliability: pl.DataFrame
    queries: pl.DataFrame


def estimators_of(choice: str) -> tuple[str, ...]:
    return EVIDENCES if choice == "all" else (choice,)


def calibrated_estimators(engine: Engine, dataset: str, techniques: list[str], settings: ConfidenceSettings,
                          estimators: tuple[str, ...]) -> pl.DataFrame:
    """(technique, estimator, query_id, fold, top1_ref_id, value, p, correct) of each estimator,
    p from the calibrator fitted on the other folds (docs/methods.md §4 folds)."""
    ids = evidence_queries(engine, dataset, techniques)
    training, test = cross_validation_split(fold_frame(ids, int(settings.folds), settings.fold_order,
                                                       int(settings.seed)))
    parts = [calibrated(engine, dataset, techniques, settings.evidence_settings(e), training, test)
             .with_columns(pl.lit(e).alias("estimator")) for e in estimators]
    return (pl.concat(parts).rename({"model": "fold"})
            .select("technique", "estimator", "query_id", "fold", "top1_ref_id", "value", "p", "correct"))


def confidence_table(engine: Engine, dataset: str, techniques: list[str],
                     settings: ConfidenceSettings = ConfidenceSettings()) -> Confidence:
    """docs/methods.md §12 per technique (sorted ids) and estimator (top1, margin, ratio, zscore)."""
    settings.validate()
    estimators = estimators_of(settings.estimator)
    queries = calibrated_estimators(engine, dataset, sorted(techniques), settings, estimators)
    system = pl.concat_str("technique", pl.lit(SEPARATOR), "estimator").alias("system")
    scored = queries.select(system, "query_id", "correct", pl.col("value").alias("score"))
    metrics = system_metrics(engine, scored).select("system", "n_queries", "n_correct", "auc_pr")
    with engine.pipeline("confidence") as p:
        p.frame("scored_outcomes", scored.select("system", "correct", "score"))
        p.frame("calibrated_outcomes", queries.select(system, "correct", "p"))
        p.step("confidence_auroc", "confidence/auroc")
        p.step("reliability_bins", "confidence/reliability", bins=ECE_BINS)
        p.step("confidence_error", "confidence/calibration_error")
        auroc, reliability, error = p.fetch("confidence_auroc", "reliability_bins", "confidence_error")
    order = pl.DataFrame({"estimator": list(estimators), "_e": list(range(len(estimators)))})

    def split(frame: pl.DataFrame) -> pl.DataFrame:
        parts = pl.col("system").str.split_exact(SEPARATOR, 1)
        return (frame.with_columns(parts.struct.field("field_0").alias("technique"),
                                   parts.struct.field("field_1").alias("estimator"))
                .with_columns(pl.lit(settings.calibration).alias("calibration")).drop("system"))

    table = (split(metrics.join(auroc, on="system", how="left").join(error, on="system", how="left"))
             .with_columns(pl.col("auroc").fill_null(float("nan")))
             .join(order, on="estimator").sort("technique", "_e").select(CONFIDENCE_COLUMNS))
    rel = (split(reliability).join(order, on="estimator")
           .with_columns((pl.col("bin") / ECE_BINS).alias("p_lower"), ((pl.col("bin") + 1) / ECE_BINS).alias("p_upper"))
           .sort("technique", "_e", "bin").select(RELIABILITY_COLUMNS))
    return Confidence(table, rel, queries.sort("technique", "estimator", "query_id"))
