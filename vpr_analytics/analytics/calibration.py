"""Calibration of a confidence estimator into p(q) = P(correct | estimator) (docs/methods.md §12).

A *model* is trained on a set of queries and decides another (the (model, query_id) frames
of evidence.cross_validation_split, or nested ones): `calibrated` returns, per technique and
test query, the estimator's value and its p from the model that decides the query.

- `isotonic`: isotonic regression of correct on the value over the model's training queries,
  exactly as sklearn.isotonic.IsotonicRegression(y_min=0, y_max=1, increasing=True,
  out_of_bounds="clip") (`isotonic_fit` / `isotonic_predict`, numpy; tests compare with
  scikit-learn). So that SwitchHit's query-level complementarity keeps its meaning, the
  likelihoods are p / P(M) and (1 - p) / (1 - P(M)) (densities relative to the training
  distribution of the value: their ratio is the Bayes factor); NULL (no evidence) when the
  training prior P(M) is 0 or 1.
- `minmax` / `raw`: the binned posterior of docs/methods.md §3 (evidence.add_evidence_steps).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..settings.analyses import EvidenceSettings
from .evidence import add_evidence_steps, require_score_moments

VALUE_COLUMNS = ["technique", "query_id", "top1_ref_id", "correct", "value"]
CALIBRATED_COLUMNS = ["technique", "model", "query_id", "top1_ref_id", "correct", "value", "p", "prior_match",
                      "likelihood_match", "likelihood_mismatch"]


@dataclass(frozen=True)
class Isotonic:
    """A fitted isotonic calibrator: the interpolation knots (x ascending, y non-decreasing)."""

    x: np.ndarray
    y: np.ndarray


def _unique_means(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sorted x merged where consecutive values differ by less than float64's resolution (as
    scikit-learn's _make_unique): the group's first x, its weighted mean y and summed weight."""
    eps = np.finfo(np.float64).resolution
    starts = [0]
    current = x[0]
    for j in range(1, x.size):
        if x[j] - current >= eps:
            starts.append(j)
            current = x[j]
    idx = np.asarray(starts)
    sum_w = np.add.reduceat(w, idx)
    sum_wy = np.add.reduceat(w * y, idx)
    return x[idx], sum_wy / sum_w, sum_w


def _pool_adjacent_violators(y: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The non-decreasing least-squares fit of y with weights w (pool adjacent violators, the
    single-pass form with backtracking that scikit-learn uses, so the sums run in its order)."""
    y = y.astype(np.float64).copy()
    w = w.astype(np.float64).copy()
    n = y.size
    target = np.arange(n)
    i = 0
    while i < n:
        k = int(target[i]) + 1
        if k == n:
            break
        if y[i] < y[k]:
            i = k
            continue
        sum_wy = w[i] * y[i]
        sum_w = w[i]
        while True:
            prev_y = y[k]
            sum_wy += w[k] * y[k]
            sum_w += w[k]
            k = int(target[k]) + 1
            if k == n or prev_y < y[k]:
                y[i] = sum_wy / sum_w
                w[i] = sum_w
                target[i] = k - 1
                target[k - 1] = i
                if i > 0:
                    i = int(target[i - 1])
                break
    i = 0
    while i < n:
        k = int(target[i]) + 1
        y[i + 1:k] = y[i]
        i = k
    return y


def isotonic_fit(x: np.ndarray, y: np.ndarray, weights: np.ndarray | None = None) -> Isotonic:
    """Fit p = f(x), non-decreasing, in [0, 1]: sort by (x, y), merge equal x (weighted mean of
    y), pool adjacent violators, clip to [0, 1]."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    w = np.ones_like(x) if weights is None else np.asarray(weights, dtype=np.float64)
    if x.size == 0:
        raise VprError("isotonic calibration needs at least one training query")
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise VprError("isotonic calibration needs finite values")
    order = np.lexsort((y, x))
    ux, uy, uw = _unique_means(x[order], y[order], w[order])
    return Isotonic(ux, np.clip(_pool_adjacent_violators(uy, uw), 0.0, 1.0))


def isotonic_predict(model: Isotonic, x: np.ndarray) -> np.ndarray:
    """p at x: linear interpolation between the knots; x outside them is clipped to the ends."""
    x = np.clip(np.asarray(x, dtype=np.float64), model.x[0], model.x[-1])
    if model.x.size == 1:
        return np.full(x.shape, model.y[0])
    return np.interp(x, model.x, model.y)


def estimator_values(engine: Engine, dataset: str, techniques: list[str], estimator: str) -> pl.DataFrame:
    """VALUE_COLUMNS of every technique and query (sql/evidence/values); refuses a zscore from a
    lake whose score_stats predate the mean and sd columns."""
    require_score_moments(engine, dataset, techniques, estimator)
    return engine.sql("evidence/values", dataset=dataset, techniques=list(techniques), evidence=estimator)


def calibrated(engine: Engine, dataset: str, techniques: list[str], evidence: EvidenceSettings,
               training: pl.DataFrame, test: pl.DataFrame) -> pl.DataFrame:
    """CALIBRATED_COLUMNS: per technique, model and test query of the model, p from the model's
    training queries (`evidence.calibration`: isotonic, or the binned posterior of minmax/raw)."""
    evidence.validate()
    if evidence.calibration != "isotonic":
        require_score_moments(engine, dataset, techniques, evidence.evidence)
        with engine.pipeline("calibration_bins") as p:
            _, query_step = add_evidence_steps(p, dataset, techniques, evidence, training, test)
            p.step("evidence_priors", "evidence/calibration")
            queries, priors = p.fetch(query_step, "evidence_priors")
        return (queries.join(priors.select("technique", "model", "prior_match"), on=["technique", "model"])
                .rename({"posterior": "p"}).select(CALIBRATED_COLUMNS).sort("technique", "model", "query_id"))
    values = estimator_values(engine, dataset, techniques, evidence.evidence)
    return isotonic_calibrated(values, training, test)


def isotonic_calibrated(values: pl.DataFrame, training: pl.DataFrame, test: pl.DataFrame) -> pl.DataFrame:
    """The isotonic part of `calibrated`, from VALUE_COLUMNS and the (model, query_id) frames."""
    parts = []
    train_sets = {int(m[0]): frame["query_id"].to_list() for m, frame in training.group_by("model")}
    test_sets = {int(m[0]): frame["query_id"].to_list() for m, frame in test.group_by("model")}
    for (tech,), rows in values.sort("query_id").group_by("technique", maintain_order=True):
        for model in sorted(test_sets):
            fit_rows = rows.filter(pl.col("query_id").is_in(train_sets.get(model, [])))
            if fit_rows.height == 0:
                raise VprError(f"model {model} has no training query for technique {tech!r}")
            y = fit_rows["correct"].cast(pl.Float64).to_numpy()
            iso = isotonic_fit(fit_rows["value"].to_numpy(), y)
            out = rows.filter(pl.col("query_id").is_in(test_sets[model]))
            prior = float(y.mean())
            p = isotonic_predict(iso, out["value"].to_numpy())
            defined = 0.0 < prior < 1.0
            parts.append(out.with_columns(
                pl.lit(model, dtype=pl.Int32).alias("model"),
                pl.Series("p", p),
                pl.lit(prior).alias("prior_match"),
                pl.Series("likelihood_match", p / prior if defined else [None] * len(p), dtype=pl.Float64),
                pl.Series("likelihood_mismatch", (1 - p) / (1 - prior) if defined else [None] * len(p),
                          dtype=pl.Float64),
            ))
    return pl.concat(parts).select(CALIBRATED_COLUMNS).sort("technique", "model", "query_id")
