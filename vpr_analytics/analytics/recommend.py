"""Which ensemble to deploy, estimated honestly by nested cross-validation (docs/methods.md §14).

The candidate grid comes from a registry of *families* (recommend_families.py): each lists its
candidates with their cost (the most techniques a candidate may run per query, known before
any fitting) and decides every query under every *fit* of the plan below. Selection, the
pooled held-out outcomes, the best-single baseline, Wilson intervals, McNemar and the
optimism are computed here, once, for whatever families are registered.

The plan: outer folds f = 0..F-1 (the docs/methods.md §4 scheme over the query ids). Fit f is
trained on the queries outside fold f: a trained candidate's training queries are decided by
its own inner cross-validation inside them (the same fold scheme over the training queries
only) and the held-out queries of fold f by the candidate fitted on all of them; fit F (`ALL`)
is the candidate fitted on every query, its queries decided by the outer folds' cross-
validation. An untrained candidate (a technique, a fixed fusion, a vote) decides every query
the same way in every fit. Training n_correct of candidate c in fit f counts its correct
training queries; the pick of fold f has the most (ties: lower cost, then name); the
procedure's outcome on query q is the pick of q's fold deciding q. The final pick is the
same selection over fit F's n_correct (its in-sample accuracy); the optimism is that minus
the honest held-out n_correct, in queries.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ..errors import VprError
from ..settings.analyses import RecommendSettings
from .folds import assign_folds
from .significance import mcnemar, wilson


@dataclass(frozen=True)
class Candidate:
    """One system of the grid: name (unique), family, cost (techniques per query at most) and the techniques it uses."""

    name: str
    family: str
    cost: int
    techniques: tuple[str, ...]


@dataclass
class Plan:
    """The outer and inner folds of a dataset's queries (see the module docstring).

    inner[f, q] is query q's inner fold in fit f (f < F: -1 for the held-out queries of fold f;
    fit F: the outer fold)."""

    query_ids: np.ndarray
    outer: np.ndarray
    inner: np.ndarray

    @property
    def n_folds(self) -> int:
        return int(self.inner.shape[0]) - 1

    @property
    def n_fits(self) -> int:
        return int(self.inner.shape[0])

    def training(self, fit: int) -> np.ndarray:
        """Mask of fit `fit`'s training queries (every query for fit F)."""
        return self.inner[fit] >= 0

    def models(self) -> list[tuple[int, int, np.ndarray, np.ndarray]]:
        """(fit, model, train mask, test mask) of every model a trained candidate fits: in fit f < F,
        inner model j (trained on the training queries outside inner fold j, deciding inner fold j)
        and model F (trained on all training queries, deciding fold f); in fit F, model j (outer
        cross-validation). The test masks of one fit partition the queries."""
        out = []
        k = self.n_folds
        for fit in range(self.n_fits):
            inner = self.inner[fit]
            for j in range(k):
                out.append((fit, j, (inner >= 0) & (inner != j), inner == j))
            if fit < k:
                out.append((fit, k, inner >= 0, inner < 0))
        return out


def make_plan(query_ids: np.ndarray, settings: RecommendSettings) -> Plan:
    """The plan of docs/methods.md §14 for `query_ids` (ascending)."""
    ids = np.asarray(query_ids)
    k = int(settings.folds)
    outer = assign_folds(ids, k, settings.fold_order, int(settings.seed))
    inner = np.full((k + 1, ids.size), -1, dtype=np.int32)
    for f in range(k):
        train = outer != f
        if int(train.sum()) < k:
            raise VprError(f"--folds {k}: the training queries of fold {f} ({int(train.sum())}) are fewer than "
                           f"the folds of their inner cross-validation")
        inner[f, train] = assign_folds(ids[train], k, settings.fold_order, int(settings.seed))
    inner[k] = outer
    return Plan(query_ids=ids, outer=outer, inner=inner)


class Family(Protocol):
    """A candidate family of the grid: `candidates` lists them with their costs; `decide` gives
    correct[c, fit, q] (bool, candidates x fits x queries) as the module docstring defines it;
    `transfer` decides the target's queries with `candidate` fitted on all of the training
    dataset's queries (`vpr recommend --train-dataset`)."""

    name: str

    def candidates(self, data: Any) -> list[Candidate]: ...

    def decide(self, data: Any, candidates: list[Candidate]) -> np.ndarray: ...

    def transfer(self, train: Any, target: Any, candidate: Candidate) -> np.ndarray: ...


def selection_key(names: Sequence[str], costs: np.ndarray) -> np.ndarray:
    """Candidate indices by name (the last tie-break), as lexsort keys need them."""
    order = np.argsort(np.asarray(names, dtype=object), kind="stable")
    rank = np.empty(len(names), dtype=np.int64)
    rank[order] = np.arange(len(names))
    return rank


def pick(n_correct: np.ndarray, costs: np.ndarray, name_rank: np.ndarray, allowed: np.ndarray | None = None) -> int:
    """The index of the candidate with the most correct queries; ties: lower cost, then name."""
    score = n_correct.astype(np.int64)
    if allowed is not None:
        score = np.where(allowed, score, -1)
    order = np.lexsort((name_rank, costs, -score))
    return int(order[0])


@dataclass
class FoldPick:
    fold: int
    candidate: str
    family: str
    cost: int
    train_n_correct: int
    train_n_queries: int
    held_out_n_correct: int
    held_out_n_queries: int


@dataclass
class Procedure:
    """A selection procedure's pooled held-out outcomes (one per query, aligned with the plan's ids)."""

    correct: np.ndarray
    folds: list[FoldPick]

    @property
    def n_correct(self) -> int:
        return int(self.correct.sum())


@dataclass
class Recommendation:
    """Everything `vpr recommend` reports (compute first, display after)."""

    dataset: str
    train_dataset: str  # = dataset unless --train-dataset
    settings: RecommendSettings
    candidates: list[Candidate]
    query_ids: np.ndarray
    recommended: Procedure
    best_single: Procedure
    comparison: dict[str, Any]  # mcnemar(recommended, best single) record
    final_pick: Candidate
    final_in_sample_n_correct: int
    final_in_sample_n_queries: int
    best_single_final: Candidate
    family_best: list[FoldPick]  # per fold and family: its best candidate by training n_correct
    families: list[str]
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def transfer(self) -> bool:
        return self.train_dataset != self.dataset

    @property
    def n_queries(self) -> int:
        return int(self.query_ids.size)


def _wilson(n: int, total: int) -> tuple[float, float]:
    low, high = wilson(n, total)
    return float(low), float(high)


def to_dict(rec: Recommendation) -> dict[str, Any]:
    """The recommendation as named fields (the `--format json` document; README "vpr recommend")."""
    q = rec.n_queries

    def proc(p: Procedure, final: Candidate) -> dict[str, Any]:
        low, high = _wilson(p.n_correct, q)
        return {"held_out_n_correct": p.n_correct, "held_out_n_queries": q, "held_out_accuracy": p.n_correct / q,
                "held_out_accuracy_low": low, "held_out_accuracy_high": high,
                "final_pick": final.name, "final_family": final.family, "final_cost": final.cost}

    in_q = rec.final_in_sample_n_queries
    in_acc = rec.final_in_sample_n_correct / in_q
    held = rec.recommended.n_correct / q
    return {
        "dataset": rec.dataset,
        "train_dataset": rec.train_dataset,
        "evaluation": "transfer" if rec.transfer else "nested",
        "folds_k": int(rec.settings.folds),
        "fold_order": rec.settings.fold_order,
        "max_cost": rec.settings.max_cost,
        "families": rec.families,
        "n_candidates": len(rec.candidates),
        "n_queries": q,
        "recommended": proc(rec.recommended, rec.final_pick),
        "best_single": proc(rec.best_single, rec.best_single_final),
        "mcnemar": {**rec.comparison, "first": "recommended", "second": "best_single"},
        "final_pick": {"candidate": rec.final_pick.name, "family": rec.final_pick.family, "cost": rec.final_pick.cost,
                       "techniques": list(rec.final_pick.techniques),
                       "fitted_on": rec.train_dataset,
                       "in_sample_n_correct": rec.final_in_sample_n_correct, "in_sample_n_queries": in_q,
                       "in_sample_accuracy": in_acc},
        "optimism_accuracy": in_acc - held,
        "optimism_queries": (rec.final_in_sample_n_correct - rec.recommended.n_correct) if not rec.transfer else None,
        "folds": [{"fold": f.fold, "pick": f.candidate, "family": f.family, "cost": f.cost,
                   "train_n_correct": f.train_n_correct, "train_n_queries": f.train_n_queries,
                   "held_out_n_correct": f.held_out_n_correct, "held_out_n_queries": f.held_out_n_queries,
                   "held_out_accuracy": f.held_out_n_correct / f.held_out_n_queries if f.held_out_n_queries else None,
                   "best_single": b.candidate, "best_single_held_out_n_correct": b.held_out_n_correct}
                  for f, b in zip(rec.recommended.folds, rec.best_single.folds, strict=True)],
        "family_best": [{"fold": f.fold, "family": f.family, "candidate": f.candidate, "cost": f.cost,
                         "train_n_correct": f.train_n_correct, "held_out_n_correct": f.held_out_n_correct,
                         "held_out_n_queries": f.held_out_n_queries} for f in rec.family_best],
        "seconds": rec.seconds,
        "notes": rec.notes,
    }


def _fold_pick(plan: Plan, correct: np.ndarray, c: int, fold: int, cands: list[Candidate], n_train: np.ndarray,
               fold_label: int | None = None) -> FoldPick:
    held = plan.outer == fold
    return FoldPick(fold=fold if fold_label is None else fold_label, candidate=cands[c].name, family=cands[c].family,
                    cost=cands[c].cost, train_n_correct=int(n_train[c, fold]),
                    train_n_queries=int(plan.training(fold).sum()),
                    held_out_n_correct=int(correct[c, fold, held].sum()), held_out_n_queries=int(held.sum()))


def nested_selection(plan: Plan, candidates: list[Candidate], correct: np.ndarray,
                     allowed: np.ndarray) -> tuple[Procedure, np.ndarray]:
    """The procedure over the `allowed` candidates: per outer fold the pick by training n_correct
    (ties: lower cost, then name) and its held-out decisions pooled; also the (C x fits) training
    n_correct matrix (fit F: in-sample)."""
    k = plan.n_folds
    costs = np.array([c.cost for c in candidates], dtype=np.int64)
    rank = selection_key([c.name for c in candidates], costs)
    n_train = np.stack([correct[:, f, plan.training(f)].sum(axis=1) for f in range(plan.n_fits)], axis=1)
    pooled = np.zeros(plan.query_ids.size, dtype=bool)
    picks = []
    for f in range(k):
        c = pick(n_train[:, f], costs, rank, allowed)
        held = plan.outer == f
        pooled[held] = correct[c, f, held]
        picks.append(_fold_pick(plan, correct, c, f, candidates, n_train))
    return Procedure(correct=pooled, folds=picks), n_train


def family_best(plan: Plan, candidates: list[Candidate], correct: np.ndarray, n_train: np.ndarray,
                families: list[str]) -> list[FoldPick]:
    """Per outer fold and family, the family's own pick and its held-out n_correct (the report's chart)."""
    costs = np.array([c.cost for c in candidates], dtype=np.int64)
    rank = selection_key([c.name for c in candidates], costs)
    fam = np.array([c.family for c in candidates], dtype=object)
    out = []
    for f in range(plan.n_folds):
        for name in families:
            allowed = fam == name
            if allowed.any():
                out.append(_fold_pick(plan, correct, pick(n_train[:, f], costs, rank, allowed), f, candidates, n_train))
    return out


def final_pick(n_in_sample: np.ndarray, candidates: list[Candidate], allowed: np.ndarray) -> int:
    costs = np.array([c.cost for c in candidates], dtype=np.int64)
    return pick(n_in_sample, costs, selection_key([c.name for c in candidates], costs), allowed)


def evaluate_nested(dataset: str, settings: RecommendSettings, plan: Plan, candidates: list[Candidate],
                    correct: np.ndarray, families: list[str], notes: list[str]) -> Recommendation:
    """Selection, pooled outcomes, baseline, McNemar and optimism from correct[c, fit, q]."""
    everything = np.ones(len(candidates), dtype=bool)
    singles = np.array([c.family == "single" for c in candidates])
    recommended, n_train = nested_selection(plan, candidates, correct, everything)
    baseline, _ = nested_selection(plan, candidates, correct, singles)
    k = plan.n_folds
    final = final_pick(n_train[:, k], candidates, everything)
    final_single = final_pick(n_train[:, k], candidates, singles)
    return Recommendation(
        dataset=dataset, train_dataset=dataset, settings=settings, candidates=candidates, query_ids=plan.query_ids,
        recommended=recommended, best_single=baseline, comparison=mcnemar(recommended.correct, baseline.correct),
        final_pick=candidates[final], final_in_sample_n_correct=int(n_train[final, k]),
        final_in_sample_n_queries=int(plan.query_ids.size), best_single_final=candidates[final_single],
        family_best=family_best(plan, candidates, correct, n_train, families), families=families, notes=notes)


def evaluate_transfer(dataset: str, train_dataset: str, settings: RecommendSettings, candidates: list[Candidate],
                      in_sample: np.ndarray, n_train_queries: int, target_ids: np.ndarray,
                      decide_on_target: Callable[[Candidate], np.ndarray], families: list[str],
                      notes: list[str]) -> Recommendation:
    """Select on all of the training dataset (in-sample n_correct of each candidate, fit F) and
    decide the target's queries with the pick and with the best single technique."""
    everything = np.ones(len(candidates), dtype=bool)
    singles = np.array([c.family == "single" for c in candidates])
    final = final_pick(in_sample, candidates, everything)
    final_single = final_pick(in_sample, candidates, singles)
    rec_correct = np.asarray(decide_on_target(candidates[final]), dtype=bool)
    single_correct = np.asarray(decide_on_target(candidates[final_single]), dtype=bool)
    return Recommendation(
        dataset=dataset, train_dataset=train_dataset, settings=settings, candidates=candidates, query_ids=target_ids,
        recommended=Procedure(rec_correct, []), best_single=Procedure(single_correct, []),
        comparison=mcnemar(rec_correct, single_correct), final_pick=candidates[final],
        final_in_sample_n_correct=int(in_sample[final]), final_in_sample_n_queries=int(n_train_queries),
        best_single_final=candidates[final_single], family_best=[], families=families, notes=notes)
