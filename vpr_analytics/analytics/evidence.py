"""Bayesian evidence of a technique's top-1 match (docs/methods.md §3, thesis chapter 4).

Per technique and *model* (a model is trained on a set of queries: the other folds under
cross-validation, or the whole dataset), the SQL statistics under sql/evidence/ compute the
calibration, prior, per-bin counts, likelihoods and posterior; `fit_evidence` runs them in
order over registered views, and returns the per-bin table and the per-query evidence.

Edge rules, each in one place:
- calibration: max == min gives z = 0 (sql/evidence/calibrated.sql);
- likelihoods: a zero denominator (an empty bin under `thesis`) leaves both likelihoods NULL,
  "no evidence", and the posterior is then the prior, as it is for a zero denominator
  (sql/evidence/likelihoods.sql);
- ratios (Bayes factor, query-level complementarity): `safe_ratio` below.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..settings.analyses import EVIDENCES, EvidenceSettings, FoldSettings
from .folds import fold_frame

EvidenceConfig = EvidenceSettings  # the docs/methods.md §3 settings, declared in vpr_analytics/settings/
WHOLE_MODEL = -1  # the model trained on every query (no cross-validation)

BIN_COLUMNS = [
    "technique", "fold", "bin", "z_lower", "z_upper", "n_bin", "n_match_bin", "n_mismatch_bin",
    "prior_match", "likelihood_match", "likelihood_mismatch", "posterior_match", "bayes_factor",
    "log2_bayes_factor", "value_min", "value_max",
]


def _choice(flag: str, value: str, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise VprError(f"{flag} must be one of {', '.join(allowed)}, got {value!r}")


def safe_ratio(numerator: pl.Expr, denominator: pl.Expr) -> pl.Expr:
    """numerator / denominator with the one edge rule of docs/methods.md §3-4 for likelihood ratios.

    x / 0 with x > 0 is +inf; 0 / 0 is 1.0; a null on either side (no evidence) is 1.0.
    Both sides are likelihoods or products of them, so never negative.
    """
    return (
        pl.when(numerator.is_null() | denominator.is_null()).then(pl.lit(1.0))
        .when(denominator > 0).then(numerator / denominator)
        .when(numerator > 0).then(pl.lit(math.inf))
        .otherwise(pl.lit(1.0))
    )


def with_bayes_factor(frame: pl.DataFrame) -> pl.DataFrame:
    """Add bayes_factor = P(b|M) / P(b|~M) (by `safe_ratio`) and its log2 (inf -> inf, 0 -> -inf)."""
    bf = safe_ratio(pl.col("likelihood_match"), pl.col("likelihood_mismatch"))
    return frame.with_columns(bf.alias("bayes_factor")).with_columns(
        pl.when(pl.col("bayes_factor") == 0).then(pl.lit(-math.inf))
        .otherwise(pl.col("bayes_factor").log(2)).alias("log2_bayes_factor")
    )


@dataclass
class EvidenceModel:
    """The fitted evidence: `bins` (one row per technique, model and bin) and `queries` (one
    row per technique and test query: model, value, z, bin, likelihoods, posterior, match)."""

    bins: pl.DataFrame
    queries: pl.DataFrame
    values: pl.DataFrame
    training: pl.DataFrame


def evidence_values(engine: Engine, dataset: str, techniques: list[str], evidence: str = EvidenceSettings.evidence) -> pl.DataFrame:
    """SQL evidence/values for `techniques` (checked to exist), every query of the dataset."""
    _choice("--evidence", evidence, EVIDENCES)
    values = engine.sql("evidence/values", dataset=dataset, evidence=evidence)
    present = set(values["technique"].unique().to_list())
    missing = [t for t in techniques if t not in present]
    if missing:
        raise VprError(f"technique(s) {', '.join(missing)} not in the outcomes of dataset {dataset!r}; "
                       f"it has: {', '.join(sorted(present)) or 'nothing'}")
    values = values.filter(pl.col("technique").is_in(techniques))
    counts = values.group_by("technique").len()
    if counts["len"].n_unique() > 1:
        raise VprError(f"dataset {dataset!r}: the techniques do not cover the same queries ({counts.rows()})")
    return values


def cross_validation_split(folds: pl.DataFrame) -> tuple[pl.DataFrame, pl.DataFrame]:
    """(training, test) membership frames (model, query_id) from a (query_id, fold) frame:
    model f is trained on every query outside fold f and decides the queries of fold f."""
    models = folds.select(pl.col("fold").unique().sort().alias("model"))
    training = models.join(folds, how="cross").filter(pl.col("fold") != pl.col("model"))
    test = folds.select(pl.col("fold").alias("model"), "query_id")
    return (training.select(pl.col("model").cast(pl.Int32), pl.col("query_id").cast(pl.Int32)),
            test.select(pl.col("model").cast(pl.Int32), pl.col("query_id").cast(pl.Int32)))


def whole_split(query_ids: pl.Series) -> tuple[pl.DataFrame, pl.DataFrame]:
    """One model (WHOLE_MODEL) trained on every query and deciding every query."""
    frame = pl.DataFrame({"model": pl.Series([WHOLE_MODEL] * len(query_ids), dtype=pl.Int32),
                          "query_id": query_ids.cast(pl.Int32)})
    return frame, frame


def fit_evidence(engine: Engine, dataset: str, techniques: list[str], config: EvidenceConfig,
                 training: pl.DataFrame | None = None, test: pl.DataFrame | None = None) -> EvidenceModel:
    """Fit docs/methods.md §3 per technique and model; `training`/`test` are (model, query_id) frames
    (default: one model trained on, and deciding, the whole dataset)."""
    config.validate()
    values = evidence_values(engine, dataset, techniques, config.evidence)
    if training is None or test is None:
        training, test = whole_split(values["query_id"].unique().sort())
    engine.register("evidence_values", values)
    engine.register("evidence_training", training)
    engine.register("evidence_test", test)
    engine.register("evidence_calibration", engine.sql("evidence/calibration"))
    engine.register("evidence_calibrated",
                    engine.sql("evidence/calibrated", calibration=config.calibration, bins=int(config.bins)))
    engine.register("evidence_bin_ids", pl.DataFrame({"bin": pl.Series(range(config.bins), dtype=pl.Int32)}))
    engine.register("evidence_bin_counts", engine.sql("evidence/bin_counts"))
    bins = engine.sql("evidence/likelihoods", likelihood=config.likelihood, alpha=float(config.alpha),
                      bins=int(config.bins))
    engine.register("evidence_likelihoods", bins)
    queries = engine.sql("evidence/query_evidence")
    return EvidenceModel(bins=with_bayes_factor(bins), queries=queries, values=values, training=training)


def evidence_table(engine: Engine, dataset: str, technique: str, config: EvidenceConfig,
                   folds: int | None = None, fold: int | None = None, fold_order: str = FoldSettings.fold_order,
                   seed: int = FoldSettings.seed) -> pl.DataFrame:
    """The per-bin table of one technique (columns BIN_COLUMNS): trained on the whole dataset,
    or with `folds` = k on every fold but `fold` (all k models when `fold` is None)."""
    training = test = None
    if folds is not None:
        ids = evidence_values(engine, dataset, [technique], config.evidence)["query_id"].sort()
        split = fold_frame(ids.to_numpy(), folds, fold_order, seed)
        if fold is not None and not 0 <= fold < folds:
            raise VprError(f"--fold must be in 0..{folds - 1}, got {fold}")
        training, test = cross_validation_split(split)
    elif fold is not None:
        raise VprError("--fold needs --folds K")
    model = fit_evidence(engine, dataset, [technique], config, training, test)
    b = model.bins
    if fold is not None:
        b = b.filter(pl.col("model") == fold)
    return b.with_columns(
        pl.when(pl.col("model") == WHOLE_MODEL).then(None).otherwise(pl.col("model")).alias("fold"),
        (pl.col("bin") / config.bins).alias("z_lower"),
        ((pl.col("bin") + 1) / config.bins).alias("z_upper"),
    ).select(BIN_COLUMNS).sort("technique", "fold", "bin")
