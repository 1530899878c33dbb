"""Bayesian evidence of a technique's top-1 match (docs/methods.md §3, thesis chapter 4).

Per technique and *model* (a model is trained on a set of queries: the other folds under
cross-validation, or the whole dataset), the SQL statistics under sql/evidence/ compute the
calibration, prior, per-bin counts, likelihoods and posterior; `add_evidence_steps` adds them
to a pipeline (sqlpipeline) as named steps, and `fit_evidence` fetches from it the per-bin
table and the per-query evidence (two queries; the steps both need are computed once).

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

import numpy as np
import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..settings.analyses import EVIDENCES, EvidenceSettings, FoldSettings
from ..sqlpipeline import Pipeline
from .catalog import dataset_query_ids, technique_query_counts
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
    training: pl.DataFrame


def evidence_queries(engine: Engine, dataset: str, techniques: list[str]) -> np.ndarray:
    """The query ids (ascending) that `techniques` answer in `dataset`, after checking each has
    outcomes there and all cover the same number of queries."""
    counts = dict(technique_query_counts(engine, dataset))
    missing = [t for t in techniques if t not in counts]
    if missing:
        raise VprError(f"technique(s) {', '.join(missing)} not in the outcomes of dataset {dataset!r}; "
                       f"it has: {', '.join(sorted(counts)) or 'nothing'}")
    mine = sorted({(t, counts[t]) for t in techniques})
    if len({n for _, n in mine}) > 1:
        raise VprError(f"dataset {dataset!r}: the techniques do not cover the same queries ({mine})")
    return dataset_query_ids(engine, dataset, techniques)


def require_score_moments(engine: Engine, dataset: str, techniques: list[str], evidence: str) -> None:
    """Refuse the `zscore` estimator on techniques whose score_stats predate mean_similarity and
    sd_similarity (read as NULL), naming the remedy: re-ingest."""
    if evidence != "zscore":
        return
    old = engine.query("SELECT technique FROM score_stats WHERE dataset = $d AND list_contains($t, technique) "
                       "AND (mean_similarity IS NULL OR sd_similarity IS NULL) ORDER BY technique LIMIT 1",
                       {"d": dataset, "t": list(techniques)})
    if old.height:
        raise VprError(f"dataset {dataset!r}, technique {old['technique'][0]!r}: score_stats has no "
                       f"mean_similarity/sd_similarity (ingested before the zscore estimator existed); re-ingest "
                       f"it (vpr pipeline --reingest, or vpr ingest again) to compute them")


def cross_validation_split(folds: pl.DataFrame) -> tuple[pl.DataFrame, pl.DataFrame]:
    """(training, test) membership frames (model, query_id) from a (query_id, fold) frame:
    model f is trained on every query outside fold f and decides the queries of fold f."""
    models = folds.select(pl.col("fold").unique().sort().alias("model"))
    training = models.join(folds, how="cross").filter(pl.col("fold") != pl.col("model"))
    test = folds.select(pl.col("fold").alias("model"), "query_id")
    return (training.select(pl.col("model").cast(pl.Int32), pl.col("query_id").cast(pl.Int32)),
            test.select(pl.col("model").cast(pl.Int32), pl.col("query_id").cast(pl.Int32)))


def whole_split(query_ids: np.ndarray | pl.Series) -> tuple[pl.DataFrame, pl.DataFrame]:
    """One model (WHOLE_MODEL) trained on every query and deciding every query."""
    ids = pl.Series(np.asarray(query_ids)).cast(pl.Int32)
    frame = pl.DataFrame({"model": pl.Series([WHOLE_MODEL] * len(ids), dtype=pl.Int32), "query_id": ids})
    return frame, frame


def add_evidence_steps(p: Pipeline, dataset: str, techniques: list[str], config: EvidenceConfig,
                       training: pl.DataFrame, test: pl.DataFrame, *,
                       values: pl.DataFrame | None = None) -> tuple[str, str]:
    """Add the evidence of docs/methods.md §3 to `p` as steps evidence_values, evidence_training,
    evidence_test, evidence_calibration, evidence_calibrated, evidence_bin_ids,
    evidence_bin_counts, evidence_likelihoods (per bin) and evidence_query (per test query);
    returns the names of the last two. `values` (rows of evidence/values) replaces the first
    step: a model trained on one dataset's queries and deciding another's (`vpr recommend
    --train-dataset`) gets both datasets' values there, query ids kept apart by the caller."""
    p.frame("evidence_training", training)
    p.frame("evidence_test", test)
    p.frame("evidence_bin_ids", pl.DataFrame({"bin": pl.Series(range(config.bins), dtype=pl.Int32)}))
    if values is not None:
        p.frame("evidence_values", values)
    else:
        p.step("evidence_values", "evidence/values", dataset=dataset, techniques=list(techniques),
               evidence=config.evidence)
    p.step("evidence_calibration", "evidence/calibration")
    p.step("evidence_calibrated", "evidence/calibrated", calibration=config.calibration, bins=int(config.bins))
    p.step("evidence_bin_counts", "evidence/bin_counts")
    p.step("evidence_likelihoods", "evidence/likelihoods", likelihood=config.likelihood, alpha=float(config.alpha),
           bins=int(config.bins))
    p.step("evidence_query", "evidence/query_evidence")
    return "evidence_likelihoods", "evidence_query"


def fit_evidence(engine: Engine, dataset: str, techniques: list[str], config: EvidenceConfig,
                 training: pl.DataFrame | None = None, test: pl.DataFrame | None = None) -> EvidenceModel:
    """Fit docs/methods.md §3 per technique and model; `training`/`test` are (model, query_id) frames
    (default: one model trained on, and deciding, the whole dataset)."""
    config.validate()
    ids = evidence_queries(engine, dataset, techniques)
    require_score_moments(engine, dataset, techniques, config.evidence)
    if training is None or test is None:
        training, test = whole_split(ids)
    with engine.pipeline("evidence") as p:
        bins_step, query_step = add_evidence_steps(p, dataset, techniques, config, training, test)
        bins, queries = p.fetch(bins_step, query_step)
    return EvidenceModel(bins=with_bayes_factor(bins), queries=queries, training=training)


def evidence_table(engine: Engine, dataset: str, technique: str, config: EvidenceConfig,
                   folds: int | None = None, fold: int | None = None, fold_order: str = FoldSettings.fold_order,
                   seed: int = FoldSettings.seed) -> pl.DataFrame:
    """The per-bin table of one technique (columns BIN_COLUMNS): trained on the whole dataset,
    or with `folds` = k on every fold but `fold` (all k models when `fold` is None)."""
    training = test = None
    if config.calibration == "isotonic":
        raise VprError("--calibration isotonic has no bins: the per-bin table needs minmax or raw "
                       "(vpr confidence --reliability shows the isotonic calibration)")
    if folds is not None:
        _choice("--evidence", config.evidence, EVIDENCES)
        split = fold_frame(evidence_queries(engine, dataset, [technique]), folds, fold_order, seed)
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
