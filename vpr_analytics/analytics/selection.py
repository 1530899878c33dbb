"""Calibrated selection over an ordered technique list (docs/methods.md §12).

Every technique's estimator is calibrated into p(q) under cross-validation (analytics/calibration.py);
`argmax` answers with the technique of highest p (ties: input order; cost = every technique);
`cascade` runs them in order and accepts the first with p > theta, else the highest p among all
(cost = techniques run). The decisions are numpy over (members x queries) arrays.

`--estimator auto` chooses the estimator honestly by nesting: for each outer fold f, every
estimator is calibrated by an inner cross-validation over the queries outside f (the same
fold rule applied to them), the selection is decided on those training queries, and the
estimator with the most correct training decisions (ties: the order top1, margin, ratio,
zscore) decides fold f, with its calibrator fitted on all the training queries. The test
queries of f never influence the choice.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..settings.analyses import EVIDENCES, SelectSettings
from .calibration import calibrated
from .evidence import cross_validation_split, evidence_queries
from .folds import fold_frame
from .significance import discordant_counts, with_significance, with_wilson

DECISION_COLUMNS = ["query_id", "fold", "estimator", "chosen", "top1_ref_id", "p", "correct", "techniques_run"]
SUMMARY_COLUMNS = ["system", "n_correct", "accuracy", "accuracy_low", "accuracy_high", "cost", "oracle_gain_share",
                   "best_member", "n_first_only", "n_second_only", "z", "p_value", "significant", "z_significant"]
ORACLE = "oracle"


def system_name(mode: str) -> str:
    return f"select_{mode}"


@dataclass
class Probabilities:
    """Calibrated p of every technique (sorted ids) and query for each estimator under the outer
    folds, and, for `auto`, under the inner folds of each outer fold (model ids k + f k + g)."""

    techniques: list[str]
    query_ids: np.ndarray  # Q ascending
    fold: np.ndarray  # Q, the outer fold
    correct: np.ndarray  # T x Q
    top1_ref_id: np.ndarray  # T x Q
    outer: dict[str, np.ndarray]  # estimator -> T x Q p (the query's outer model)
    inner: dict[str, dict[int, tuple[np.ndarray, np.ndarray]]]  # estimator -> fold -> (query positions, T x n p)


def check_list(techniques: list[str], *, minimum: int = 2) -> list[str]:
    techniques = list(techniques)
    dup = sorted({t for t in techniques if techniques.count(t) > 1})
    if dup:
        raise VprError(f"technique(s) {', '.join(dup)} listed more than once")
    if len(techniques) < minimum:
        raise VprError(f"calibrated selection needs at least {minimum} techniques, got {len(techniques)}: "
                       f"{', '.join(techniques) or 'none'}")
    return techniques


def _grid(frame: pl.DataFrame, column: str, techniques: list[str], n_q: int) -> np.ndarray:
    return frame.sort("technique", "query_id")[column].to_numpy().reshape(len(techniques), n_q)


def probabilities(engine: Engine, dataset: str, techniques: list[str], settings: SelectSettings) -> Probabilities:
    """The calibrations a selection needs, each fitted once for every technique (and so shared by
    every combination of --all-combinations)."""
    settings.validate()
    techs = sorted(techniques)
    ids = evidence_queries(engine, dataset, techs)
    k = int(settings.folds)
    folds = fold_frame(ids, k, settings.fold_order, int(settings.seed))
    training, test = cross_validation_split(folds)
    estimators = EVIDENCES if settings.estimator == "auto" else (settings.estimator,)
    if settings.estimator == "auto":  # the inner models: fold rule applied to each outer training set
        inner_train, inner_test = [training], [test]
        for f in range(k):
            outside = np.sort(folds.filter(pl.col("fold") != f)["query_id"].to_numpy())
            if outside.size < k:
                raise VprError(f"--estimator auto: fold {f}'s {outside.size} training queries cannot be split "
                               f"into {k} inner folds")
            tr, te = cross_validation_split(fold_frame(outside, k, settings.fold_order, int(settings.seed)))
            offset = pl.col("model") + k + f * k
            inner_train.append(tr.with_columns(offset.cast(pl.Int32)))
            inner_test.append(te.with_columns(offset.cast(pl.Int32)))
        training, test = pl.concat(inner_train), pl.concat(inner_test)
    n_q = ids.size
    outer: dict[str, np.ndarray] = {}
    inner: dict[str, dict[int, tuple[np.ndarray, np.ndarray]]] = {}
    base = None
    for e in estimators:
        c = calibrated(engine, dataset, techs, settings.evidence_settings(e), training, test)
        out = c.filter(pl.col("model") < k)
        outer[e] = _grid(out, "p", techs, n_q)
        if base is None:
            base = out
        if settings.estimator == "auto":
            inner[e] = {}
            for f in range(k):
                part = c.filter((pl.col("model") >= k + f * k) & (pl.col("model") < k + (f + 1) * k))
                qs = np.unique(part["query_id"].to_numpy())
                inner[e][f] = (np.searchsorted(np.sort(ids), qs), _grid(part, "p", techs, qs.size))
    assert base is not None
    fold_of = base.filter(pl.col("technique") == techs[0]).sort("query_id")["model"].to_numpy()
    return Probabilities(techs, np.sort(ids), fold_of.astype(np.int64), _grid(base, "correct", techs, n_q),
                         _grid(base, "top1_ref_id", techs, n_q), outer, inner)


def choose(p: np.ndarray, mode: str, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """(chosen member position, techniques run) per query from p (members in input order x queries)."""
    m = p.shape[0]
    best = np.argmax(p, axis=0)  # the first maximum: ties to input order
    if mode == "argmax":
        return best, np.full(p.shape[1], m)
    ok = p > threshold
    hit = ok.any(axis=0)
    first = np.argmax(ok, axis=0)
    return np.where(hit, first, best), np.where(hit, first + 1, m)


def decide(prob: Probabilities, members: list[str], settings: SelectSettings) -> pl.DataFrame:
    """DECISION_COLUMNS of the selection over the ordered `members`, one row per query."""
    index = [prob.techniques.index(t) for t in members]
    rows = np.asarray(index)
    n_q = prob.query_ids.size
    estimator = np.empty(n_q, dtype=object)
    p = np.empty((len(members), n_q))
    if settings.estimator == "auto":
        for f in np.unique(prob.fold):
            here = prob.fold == f
            scores = []
            for e in EVIDENCES:  # training accuracy of the selection under e, inner cross-validation
                pos, ip = prob.inner[e][int(f)]
                chosen, _ = choose(ip[rows], settings.mode, float(settings.threshold))
                scores.append(int(prob.correct[rows][chosen, pos].sum()))
            pick = EVIDENCES[int(np.argmax(scores))]  # first maximum: ties in the order of EVIDENCES
            estimator[here] = pick
            p[:, here] = prob.outer[pick][rows][:, here]
    else:
        estimator[:] = settings.estimator
        p = prob.outer[settings.estimator][rows]
    chosen, cost = choose(p, settings.mode, float(settings.threshold))
    cols = np.arange(n_q)
    tech = rows[chosen]
    return pl.DataFrame({
        "query_id": prob.query_ids.astype(np.int32),
        "fold": prob.fold.astype(np.int32),
        "estimator": pl.Series(estimator.tolist(), dtype=pl.String),
        "chosen": pl.Series([prob.techniques[i] for i in tech], dtype=pl.String),
        "top1_ref_id": prob.top1_ref_id[tech, cols].astype(np.int32),
        "p": p[chosen, cols].astype(np.float64),
        "correct": prob.correct[tech, cols].astype(bool),
        "techniques_run": cost.astype(np.int32),
    })


def member_frame(prob: Probabilities, members: list[str]) -> pl.DataFrame:
    """(system, query_id, correct) of each member alone."""
    return pl.concat([pl.DataFrame({"system": t, "query_id": prob.query_ids.astype(np.int32),
                                    "correct": prob.correct[prob.techniques.index(t)].astype(bool)})
                      for t in members])


def best_member(prob: Probabilities, members: list[str]) -> str:
    """The member with the most correct queries alone (ties: earlier in the list)."""
    alone = [int(prob.correct[prob.techniques.index(t)].sum()) for t in members]
    return members[int(np.argmax(alone))]


def summary(engine: Engine, prob: Probabilities, members: list[str], decisions: pl.DataFrame,
            mode: str) -> pl.DataFrame:
    """SUMMARY_COLUMNS: the selection first, then each member (input order), then the oracle of
    the set; McNemar of the selection against the best member (docs/methods.md §7)."""
    n = decisions.height
    rows = np.asarray([prob.techniques.index(t) for t in members])
    me = system_name(mode)
    best = best_member(prob, members)
    oracle_correct = prob.correct[rows].any(axis=0)
    n_best = int(prob.correct[prob.techniques.index(best)].sum())
    n_oracle = int(oracle_correct.sum())
    counts = [int(decisions["correct"].sum())] + [int(prob.correct[i].sum()) for i in rows] + [n_oracle]
    costs = [float(np.mean(decisions["techniques_run"].to_numpy()))] + [1.0] * len(members) + [float(len(members))]
    share = [(c - n_best) / (n_oracle - n_best) if n_oracle != n_best else float("nan") for c in counts]
    frame = pl.DataFrame({"system": [me, *members, ORACLE], "n_correct": counts, "n_queries": [n] * len(counts),
                          "cost": costs, "oracle_gain_share": share, "best_member": [best] * len(counts)},
                         schema_overrides={"n_correct": pl.Int64, "n_queries": pl.Int64})
    frame = with_wilson(frame.with_columns((pl.col("n_correct") / pl.col("n_queries")).alias("accuracy")))
    long = pl.concat([decisions.select(pl.lit(me).alias("system"), pl.col("query_id").cast(pl.Int32), "correct"),
                      member_frame(prob, [best])])
    test = with_significance(discordant_counts(engine, long, pl.DataFrame({"first": [me], "second": [best]})),
                             p_name="p_value", family=False).drop("first", "second")
    return (frame.join(test.with_columns(pl.lit(me).alias("system")), on="system", how="left")
            .select(SUMMARY_COLUMNS))


def combination_lists(techniques: list[str], size: int) -> list[list[str]]:
    """Every `size`-subset of `techniques`, in input order (the cascade's order)."""
    if size < 2:
        raise VprError(f"--all-combinations needs a size >= 2, got {size}")
    if size > len(techniques):
        raise VprError(f"--all-combinations {size} needs at least {size} techniques, got {len(techniques)}")
    return [list(c) for c in itertools.combinations(techniques, size)]


def ranking(engine: Engine, prob: Probabilities, lists: list[list[str]], decided: list[pl.DataFrame],
            mode: str) -> pl.DataFrame:
    """One row per combination by gain over its best member (desc; ties in combination order),
    McNemar against that member, the combinations one Holm family."""
    me = system_name(mode)
    names = [f"{me}:{'+'.join(m)}" for m in lists]
    bests = [best_member(prob, m) for m in lists]
    long = pl.concat([d.select(pl.lit(s).alias("system"), "query_id", "correct") for s, d in zip(names, decided, strict=True)]
                     + [member_frame(prob, sorted(set(bests)))])
    counts = discordant_counts(engine, long, pl.DataFrame({"first": names, "second": bests}))
    n_q = prob.query_ids.size
    rows = []
    for members, d, best in zip(lists, decided, bests, strict=True):
        idx = np.asarray([prob.techniques.index(t) for t in members])
        n_best = int(prob.correct[prob.techniques.index(best)].sum())
        n_oracle = int(prob.correct[idx].any(axis=0).sum())
        n_c = int(d["correct"].sum())
        rows.append({"techniques": ",".join(members), "n_queries": n_q, "n_correct": n_c, "best_member": best,
                     "best_member_n_correct": n_best, "gain_queries": n_c - n_best, "oracle_n_correct": n_oracle,
                     "cost": float(np.mean(d["techniques_run"].to_numpy())),
                     "oracle_gain_share": (n_c - n_best) / (n_oracle - n_best) if n_oracle != n_best else float("nan")})
    table = pl.DataFrame(rows).with_columns(counts["n_first_only"], counts["n_second_only"],
                                             (pl.col("n_correct") / pl.col("n_queries")).alias("accuracy"))
    table = with_significance(with_wilson(table), p_name="p_value").with_row_index("_i")
    return (table.sort(["gain_queries", "_i"], descending=[True, False]).drop("_i").with_row_index("rank", offset=1)
            .select("rank", "techniques", "n_queries", "n_correct", "accuracy", "accuracy_low", "accuracy_high", "cost",
                    "best_member", "best_member_n_correct", "gain_queries", "oracle_n_correct", "oracle_gain_share",
                    "n_first_only", "n_second_only", "z", "p_value", "p_holm", "significant", "z_significant"))
