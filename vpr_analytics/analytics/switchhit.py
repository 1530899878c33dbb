"""SwitchHit (docs/methods.md §4, thesis chapter 4): start with the primary, switch while unsure.

For a test query: current = primary; accept its match if its posterior (docs/methods.md §3, from a model
trained on the other folds) exceeds theta; otherwise switch to the best untried technique,
ranked by the query-level complementarity P(C_AB) with A = primary (variant: A = current) or,
in the `dataset` ranking variant, by the training folds' dataset-level C_BA; repeat; if no
technique exceeds theta, answer with the tried one of highest posterior (ties: input order).
`order="sequential"` is the thesis's Algorithm 1 (SwitchFuse units): try in list order.

The evidence and the ranking keys are one SQL pipeline (`prepare`); the decisions are
array operations over every query of every run at once (a run is one ordered technique
list; runs of one length form one (runs x members x queries) block), so many combinations
are decided together, each switch step one vectorised step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import polars as pl
import pyarrow as pa

from ..engine import Engine
from ..errors import VprError
from ..settings.analyses import ORDERS as ORDERS
from ..settings.analyses import RANKINGS as RANKINGS
from ..settings.analyses import REFERENCES as REFERENCES
from ..settings.analyses import SwitchHitSettings
from ..sqlpipeline import Pipeline
from .calibration import calibrated, estimator_values
from .evidence import (
    add_evidence_steps,
    cross_validation_split,
    evidence_queries,
    require_score_moments,
    safe_ratio,
)
from .folds import fold_frame

SwitchHitConfig = SwitchHitSettings  # every docs/methods.md §3-4 setting, declared in vpr_analytics/settings/
DECISION_COLUMNS = ["query_id", "fold", "path", "n_switches", "chosen", "top1_ref_id", "posterior", "correct",
                    "techniques_run"]


@dataclass
class Prepared:
    """Per-technique evidence of every query under cross-validation, computed once and shared
    by every run: `queries` (technique, query_id, fold, posterior, top1_ref_id, correct,
    likelihoods) and the same as (technique x query) arrays, with the ranking keys the config
    needs as key[query, reference, technique] (larger = try first; -inf where undefined)."""

    queries: pl.DataFrame
    techniques: list[str]  # the arrays' technique order (sorted ids)
    query_ids: np.ndarray  # Q, ascending
    fold: np.ndarray  # Q
    posterior: np.ndarray  # T x Q
    top1_ref_id: np.ndarray  # T x Q
    correct: np.ndarray  # T x Q
    keys: np.ndarray | None  # Q x T x T; None for the sequential order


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
    the other folds), then the ranking keys: one pipeline, computed once for any number of runs."""
    config.validate()
    techniques = check_techniques(techniques)
    ids = evidence_queries(engine, dataset, techniques)
    require_score_moments(engine, dataset, techniques, config.evidence)
    folds = fold_frame(ids, int(config.folds), config.fold_order, int(config.seed))
    training, test = cross_validation_split(folds)
    if config.calibration == "isotonic":  # the posterior from the isotonic calibrator instead of bins
        return _prepare_isotonic(engine, dataset, techniques, config, training, test)
    with engine.pipeline("switchhit") as p:
        _, query_step = add_evidence_steps(p, dataset, techniques, config.evidence_config(), training, test)
        key_step = add_ranking_step(p, config, query_step)
        fetched = p.fetch(query_step, *([key_step] if key_step else []))
    queries = fetched[0].rename({"model": "fold"})
    return assemble(queries, fetched[1] if key_step else None, config)


def _prepare_isotonic(engine: Engine, dataset: str, techniques: list[str], config: SwitchHitConfig,
                      training: pl.DataFrame, test: pl.DataFrame) -> Prepared:
    """`prepare` under --calibration isotonic (docs/methods.md §12): each query's posterior is the
    isotonic calibrator of the other folds, its likelihoods p / P(M) and (1 - p) / (1 - P(M)); the
    ranking keys are computed from them as from the binned evidence."""
    queries = calibrated(engine, dataset, techniques, config.evidence_config(), training, test).rename(
        {"model": "fold", "p": "posterior"})
    keys = None
    if config.order == "complementarity":
        if config.ranking == "query":
            keys = engine.sql("switching/query_complementarity", inputs={"switching_query_evidence": queries})
        else:
            values = estimator_values(engine, dataset, techniques, config.evidence)
            keys = engine.sql("switching/dataset_complementarity",
                              inputs={"evidence_values": values, "evidence_training": training})
    return assemble(queries, keys, config)


def add_ranking_step(p: Pipeline, config: SwitchHitConfig, query_step: str) -> str | None:
    """The ranking keys' SQL step the config needs (none for the sequential order): query-level
    complementarity over the per-query evidence `query_step`, or the training folds' C_BA over
    the pipeline's evidence_values and evidence_training."""
    if config.order != "complementarity":
        return None
    if config.ranking == "query":
        return p.step("switching_pairs", "switching/query_complementarity",
                      inputs={"switching_query_evidence": query_step})
    return p.step("switching_pairs", "switching/dataset_complementarity")


def ranking_keys(engine: Engine, queries: pl.DataFrame, config: SwitchHitConfig) -> Prepared:
    """Prepared from given per-query evidence (technique, query_id, fold, posterior, top1_ref_id,
    correct, likelihood_match, likelihood_mismatch), the query-level ranking keys computed from it
    in SQL. The `dataset` ranking needs the training folds: `prepare` computes it."""
    if config.order == "complementarity" and config.ranking == "dataset":
        raise VprError("the dataset ranking needs the training folds' outcomes: use switchhit.prepare")
    keys = None
    if config.order == "complementarity":
        keys = engine.sql("switching/query_complementarity", inputs={"switching_query_evidence": queries})
    return assemble(queries, keys, config)


def assemble(queries: pl.DataFrame, keys: pl.DataFrame | None, config: SwitchHitConfig) -> Prepared:
    """Prepared from the per-query evidence and the ranking step's rows: P(C_AB) per query and
    ordered pair (the ratio by `safe_ratio`), or the training folds' C_BA per fold and pair."""
    techniques = sorted(queries["technique"].unique().to_list())
    index = {t: i for i, t in enumerate(techniques)}
    frame = queries.sort("technique", "query_id")
    query_ids = np.unique(frame["query_id"].to_numpy())
    n_t, n_q = len(techniques), query_ids.size
    if frame.height != n_t * n_q:
        raise VprError(f"the techniques' evidence does not cover the same {n_q} queries")

    def grid(col: str) -> np.ndarray:
        return frame[col].to_numpy().reshape(n_t, n_q)
    fold = grid("fold")[0].astype(np.int64)
    key_array = None
    if keys is not None:
        if config.ranking == "query":
            cells = keys.select("query_id", "reference", "technique",
                                safe_ratio(pl.col("numerator"), pl.col("denominator")).alias("key"))
            first = np.searchsorted(query_ids, cells["query_id"].to_numpy())
        else:
            cells = keys.select(pl.col("model").alias("fold"), "reference", "technique",
                                pl.col("complementarity").alias("key"))
            first = cells["fold"].to_numpy().astype(np.int64)
        ref = cells["reference"].replace_strict(index, return_dtype=pl.Int64).to_numpy()
        tech = cells["technique"].replace_strict(index, return_dtype=pl.Int64).to_numpy()
        value = cells["key"].fill_null(-math.inf).to_numpy().astype(np.float64)
        rows = n_q if config.ranking == "query" else int(fold.max()) + 1
        table = np.full((rows, n_t, n_t), -math.inf)
        table[first, ref, tech] = value
        key_array = table if config.ranking == "query" else table[fold]
    return Prepared(queries=queries, techniques=techniques, query_ids=query_ids, fold=fold,
                    posterior=grid("posterior").astype(np.float64), top1_ref_id=grid("top1_ref_id"),
                    correct=grid("correct").astype(bool), keys=key_array)


def runs_frame(runs: list[list[str]]) -> pl.DataFrame:
    """(run, technique, pos, primary) for ordered technique lists; run = index in `runs`."""
    rows = [(r, t, p, techs[0]) for r, techs in enumerate(runs) for p, t in enumerate(check_techniques(techs))]
    return pl.DataFrame(rows, schema={"run": pl.Int32, "technique": pl.String, "pos": pl.Int32, "primary": pl.String},
                        orient="row")


def _tried(idx: np.ndarray, prepared: Prepared, config: SwitchHitConfig) -> tuple[np.ndarray, np.ndarray]:
    """For runs `idx` (R x m technique indices, primary first): the member positions in the order
    tried (R x m x Q; past the count, filler) and how many were tried (R x Q), stopping at the
    first posterior > theta. Ties between keys go to the lower position (input order)."""
    n_r, m = idx.shape
    queries = np.arange(prepared.query_ids.size)[None, None, :]
    ok = prepared.posterior[idx] > float(config.threshold)  # R x m x Q
    pos = np.broadcast_to(np.arange(m)[None, :, None], ok.shape)
    if config.order == "sequential" or config.reference == "primary":
        if config.order == "sequential" or prepared.keys is None:
            key = -pos.astype(np.float64)
        else:  # each member's key against the primary; the primary itself first
            key = np.where(pos == 0, math.inf, prepared.keys[queries, idx[:, :1, None], idx[:, :, None]])
        order = np.lexsort((pos, -key), axis=1)
        hit = np.take_along_axis(ok, order, axis=1)
        return order, np.where(hit.any(axis=1), np.argmax(hit, axis=1) + 1, m)
    # reference "current": the untried ranked against the technique tried last, a step at a time
    assert prepared.keys is not None
    order = np.zeros(ok.shape, np.int64)
    tried = pos == 0
    current = np.zeros((n_r, ok.shape[2]), np.int64)
    done = ok[:, 0].copy()
    n_tried = np.ones(current.shape, np.int64)
    for step in range(1, m):
        last = np.take_along_axis(idx, current, axis=1)  # R x Q
        key = prepared.keys[queries, last[:, None, :], idx[:, :, None]]
        best = np.lexsort((pos, -key, tried), axis=1)[:, 0]  # untried first, key desc, then position
        go = ~done & ~tried.all(axis=1)
        order[:, step] = np.where(go, best, 0)
        tried = tried | (go[:, None, :] & (pos == best[:, None, :]))
        current = np.where(go, best, current)
        n_tried = np.where(go, step + 1, n_tried)
        done |= go & np.take_along_axis(ok, best[:, None, :], axis=1)[:, 0]
    return order, n_tried


def decide(prepared: Prepared, runs: pl.DataFrame, config: SwitchHitConfig) -> pl.DataFrame:
    """Decisions of every run (frame from `runs_frame`) for every query: one row per (run, query).

    A query not accepted anywhere has tried every member, so its fallback is the member of
    highest posterior (ties: lowest position = input order)."""
    index = {t: i for i, t in enumerate(prepared.techniques)}
    lists = runs.sort("run", "pos").group_by("run", maintain_order=True).agg("technique")
    run_ids = lists["run"].to_numpy()
    members = [list(map(index.__getitem__, ts)) for ts in lists["technique"].to_list()]
    n_q = prepared.query_ids.size
    ranked_by_query = config.order == "complementarity" and config.ranking == "query"
    parts = []
    for m in sorted({len(x) for x in members}):
        which = [i for i, x in enumerate(members) if len(x) == m]
        idx = np.array([members[i] for i in which], dtype=np.int64)
        order, n_tried = _tried(idx, prepared, config)
        post = prepared.posterior[idx]
        last = np.take_along_axis(order, (n_tried - 1)[:, None, :], axis=1)[:, 0]
        decided = np.take_along_axis(post, last[:, None, :], axis=1)[:, 0] > float(config.threshold)
        chosen_pos = np.where(decided, last, np.argmax(post, axis=1))  # argmax: the first maximum
        chosen = np.take_along_axis(idx, chosen_pos, axis=1)  # R x Q technique indices
        n_sw = n_tried - 1
        cost = np.where(n_sw == 0, 1, m if ranked_by_query else n_tried)
        path_t = idx[np.arange(len(which))[:, None, None], order]  # R x m x Q technique indices
        keep = np.arange(m)[None, :, None] < n_tried[:, None, :]
        flat = np.moveaxis(path_t, 1, 2)[np.moveaxis(keep, 1, 2)]  # run-major, query, step
        offsets = np.r_[0, np.cumsum(n_tried.reshape(-1))].astype(np.int32)
        q_cols = np.arange(n_q)
        parts.append(pl.DataFrame({
            "run": np.repeat(run_ids[which], n_q).astype(np.int32),
            "query_id": np.tile(prepared.query_ids, len(which)),
            "fold": np.tile(prepared.fold, len(which)).astype(np.int32),
            "path": _names(prepared.techniques, flat, offsets),
            "n_switches": n_sw.reshape(-1).astype(np.int32),
            "chosen": _names(prepared.techniques, chosen.reshape(-1)),
            "top1_ref_id": prepared.top1_ref_id[chosen, q_cols].reshape(-1),
            "posterior": prepared.posterior[chosen, q_cols].reshape(-1),
            "correct": prepared.correct[chosen, q_cols].reshape(-1),
            "techniques_run": cost.reshape(-1).astype(np.int32),
        }))
    return pl.concat(parts).sort("run", "query_id")


def _names(techniques: list[str], codes: np.ndarray, offsets: np.ndarray | None = None) -> pl.Series:
    """Technique ids for the integer `codes` (a list column when `offsets` are given)."""
    values: pa.Array = pa.DictionaryArray.from_arrays(pa.array(codes.astype(np.int32)), pa.array(techniques))
    if offsets is not None:
        values = pa.ListArray.from_arrays(pa.array(offsets), values)
        return pl.Series(values).cast(pl.List(pl.String))
    return pl.Series(values).cast(pl.String)


def switchhit_decisions(engine: Engine, dataset: str, techniques: list[str], config: SwitchHitConfig) -> pl.DataFrame:
    """SwitchHit over the ordered `techniques` (first = primary): one row per query with
    query_id, fold, path (list[str]), n_switches, chosen, top1_ref_id, posterior, correct,
    techniques_run (docs/methods.md §4). A single technique is allowed here and equals that technique."""
    techniques = check_techniques(techniques)
    prepared = prepare(engine, dataset, techniques, config)
    return decide(prepared, runs_frame([techniques]), config).drop("run")
