"""The candidate families of `vpr recommend` (docs/methods.md §14) and the per-dataset work they share.

Each family lists its candidates (name, cost = the most techniques it may run per query) and
decides every query under every fit of the plan (analytics/recommend.py), reusing work:
- `DatasetData` holds, computed once per dataset: the techniques' outcomes, the normalised
  similarity arrays of docs/methods.md §5 (from the SQL steps fusion/list_scores and
  fusion/normalised, the one definition of D^), the GT as a (query x ref) mask, and the
  SwitchHit evidence of every model of every fit (one evidence pipeline for all of them,
  then the query-level ranking keys and the decisions of every SwitchHit run at once,
  analytics/switchhit.py).
- Fusion, MPF and SwitchFuse fuse from those arrays in numpy. Why not `fusion.fuse_systems`:
  165 fixed subsets x Q queries x R refs on SPEDTEST is 1.5e8 joined rows in SQL, minutes on
  two cores, while the summed integers below are the same computation (each D^ floored to a
  multiple of 2^-40, exact integer sums, argmax with ties to the lowest ref id, as
  sql/fusion/fused_matches.sql) in well under a second; tests/test_recommend.py checks that
  both give the same matches.

`FAMILIES` is the registry: a new family is one more entry (calibrated selection, from
analytics/calibration.py, was added so).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..settings.analyses import (
    MpfSettings,
    RecommendSettings,
    SelectSettings,
    SwitchHitSettings,
    VoteSettings,
)
from . import catalog, fusion
from .calibration import calibrated, estimator_values, isotonic_calibrated
from .evidence import add_evidence_steps
from .metrics import alone_outcomes
from .recommend import Candidate, Family, Plan, Recommendation, evaluate_nested, evaluate_transfer, make_plan
from .switchhit import Prepared, decide, ranking_keys, runs_frame
from .units import Unit, load_units, resolve_units, union_techniques
from .voting import THESIS_SCHEMES, vote_decisions

SCALE = float(2**40)  # the floor of D^ before summing (sql/fusion/fused_matches.sql)
SWITCHHIT = SwitchHitSettings()  # docs/methods.md §3-4 defaults; the folds come from the plan
FUSION_SIZES = (2, 3)
SWITCHHIT_SIZE = 3
SELECT = SelectSettings()  # docs/methods.md §12 defaults (argmax, isotonic); the folds come from the plan
SELECT_SIZES = (2, 3)


@dataclass
class DatasetData:
    """One dataset's shared inputs for the families; arrays are (technique, query[, ref]) in the
    order of `techniques` (ascending ids) and `query_ids` (ascending)."""

    engine: Engine
    dataset: str
    techniques: list[str]
    settings: RecommendSettings
    plan: Plan
    notes: list[str] = field(default_factory=list)
    _cache: dict[str, object] = field(default_factory=dict)

    @property
    def query_ids(self) -> np.ndarray:
        return self.plan.query_ids

    def cached(self, key: str, make: Callable[[], object]) -> object:
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]

    def index(self, names: tuple[str, ...] | list[str]) -> list[int]:
        where = {t: i for i, t in enumerate(self.techniques)}
        return [where[t] for t in names]

    # --- outcomes --------------------------------------------------------------------------------
    def correct(self) -> np.ndarray:
        """T x Q: each technique's top-1 match correct."""
        def make() -> np.ndarray:
            rows = alone_outcomes(self.engine, self.dataset, self.techniques).sort("system", "query_id")
            out = rows["correct"].to_numpy().astype(bool).reshape(len(self.techniques), -1)
            if out.shape[1] != self.query_ids.size:
                raise VprError(f"dataset {self.dataset}: the techniques do not cover the same queries")
            return out
        return self.cached("correct", make)  # type: ignore[return-value]

    # --- fusion ----------------------------------------------------------------------------------
    def normalised(self) -> tuple[np.ndarray, np.ndarray]:
        """(values T x Q x R int64 = floor(D^ 2^40), gt Q x R bool): the §5 normalisation of every
        technique's vector, in SQL (fusion/list_scores, fusion/normalised); a ref a top-K list
        does not store counts with the lower bound eps (a note says so)."""
        def make() -> tuple[np.ndarray, np.ndarray]:
            sel = fusion.fixed_selection(self.query_ids, self.techniques).with_columns(pl.lit("all").alias("system"))
            with self.engine.pipeline("recommend_normalised") as p:
                p.frame("fusion_selection", sel.select("system", "query_id", "technique"))
                p.step("fusion_points", "fusion/list_scores", dataset=self.dataset)
                step = p.step("fusion_normalised", "fusion/normalised",
                              inputs={"normalise_values": "fusion_points"}, eps=fusion.EPS)
                rows = p.fetch_one(step)
            refs = np.unique(rows["ref_id"].to_numpy())
            floor_eps = np.int64(np.floor(fusion.EPS * SCALE))
            values = np.full((len(self.techniques), self.query_ids.size, refs.size), floor_eps, dtype=np.int64)
            t = rows["technique"].replace_strict({x: i for i, x in enumerate(self.techniques)},
                                                 return_dtype=pl.Int64).to_numpy()
            q = np.searchsorted(self.query_ids, rows["query_id"].to_numpy())
            r = np.searchsorted(refs, rows["ref_id"].to_numpy())
            values[t, q, r] = np.floor(rows["normalised"].to_numpy() * SCALE).astype(np.int64)
            if rows.height < values.size:
                self.notes.append(f"{self.dataset}: some techniques store top-K lists only; a ref a list lacks "
                                  "counts with the lower bound eps in the fusions (docs/methods.md §5)")
            gt_rows = self.engine.query("SELECT query_id, ref_id FROM ground_truth WHERE dataset = $d",
                                        {"d": self.dataset})
            gt = np.zeros((self.query_ids.size, refs.size), dtype=bool)
            gq = np.searchsorted(self.query_ids, gt_rows["query_id"].to_numpy())
            gr = np.searchsorted(refs, gt_rows["ref_id"].to_numpy())
            ok = (gq < self.query_ids.size) & (gr < refs.size)
            ok[ok] &= (self.query_ids[gq[ok]] == gt_rows["query_id"].to_numpy()[ok]) & \
                (refs[gr[ok]] == gt_rows["ref_id"].to_numpy()[ok])
            gt[gq[ok], gr[ok]] = True
            return values, gt
        return self.cached("normalised", make)  # type: ignore[return-value]

    def fuse_fixed(self, members: list[int]) -> np.ndarray:
        """Q: fusion of the techniques `members` (indices) for every query correct."""
        values, gt = self.normalised()
        match = values[members].sum(axis=0).argmax(axis=1)  # the first maximum: lowest ref id
        return gt[np.arange(match.size), match]

    def fuse_per_query(self, mask: np.ndarray) -> np.ndarray:
        """Q: fusion of the techniques mask[t, q] selects for each query correct."""
        values, gt = self.normalised()
        total = np.zeros(values.shape[1:], dtype=np.int64)
        for t in range(values.shape[0]):
            total += np.where(mask[t][:, None], values[t], 0)
        match = total.argmax(axis=1)
        return gt[np.arange(match.size), match]

    # --- SwitchHit evidence ----------------------------------------------------------------------
    def model_frames(self) -> tuple[pl.DataFrame, pl.DataFrame, int]:
        """(training, test) (model, query_id) frames of every model of every fit (Plan.models), the
        model id fit * width + j, and the width."""
        width = self.plan.n_folds + 1
        models = self.plan.models()

        def frame(masks: list[tuple[int, np.ndarray]]) -> pl.DataFrame:
            return pl.DataFrame({
                "model": np.concatenate([np.full(int(m.sum()), i, np.int32) for i, m in masks]),
                "query_id": np.concatenate([self.query_ids[m] for _, m in masks]).astype(np.int32)})
        return (frame([(fit * width + j, tr) for fit, j, tr, _ in models]),
                frame([(fit * width + j, te) for fit, j, _, te in models]), width)

    def prepared(self) -> list[Prepared]:
        """Per fit, the SwitchHit evidence of every technique and query (analytics/switchhit.Prepared):
        every model of every fit in one evidence pipeline, then each fit's ranking keys."""
        def make() -> list[Prepared]:
            plan = self.plan
            training, test, width = self.model_frames()
            with self.engine.pipeline("recommend_evidence") as p:
                _, query_step = add_evidence_steps(p, self.dataset, self.techniques, SWITCHHIT.evidence_config(),
                                                   training, test)
                queries = p.fetch_one(query_step)
            return [ranking_keys(self.engine, part.drop("fit"), SWITCHHIT)
                    for part in _by_fit(queries, width, plan.n_fits)]
        return self.cached("prepared", make)  # type: ignore[return-value]


def _by_fit(queries: pl.DataFrame, width: int, n_fits: int) -> list[pl.DataFrame]:
    q = queries.with_columns((pl.col("model") // width).alias("fit"), (pl.col("model") % width).alias("fold"))
    return [q.filter(pl.col("fit") == f).drop("model") for f in range(n_fits)]


def load_data(engine: Engine, dataset: str, settings: RecommendSettings,
              techniques: list[str] | None = None) -> DatasetData:
    """The dataset's shared inputs (nothing computed yet): its techniques and the plan."""
    have = catalog.dataset_techniques(engine, dataset)
    if not have:
        raise VprError(f"dataset {dataset!r} has no techniques in the lake (ingest it first)")
    missing = sorted(set(techniques or ()) - set(have))
    if missing:
        raise VprError(f"technique(s) {', '.join(missing)} not in dataset {dataset!r}; it has: {', '.join(have)}")
    techs = sorted(set(have if techniques is None else techniques))
    ids = catalog.dataset_query_ids(engine, dataset, techs)
    if ids.size == 0:
        raise VprError(f"no outcomes for dataset {dataset!r} in the lake (ingest it first)")
    return DatasetData(engine, dataset, techs, settings, make_plan(ids, settings))


def _untrained(data: DatasetData, rows: np.ndarray) -> np.ndarray:
    """C x fits x Q from per-candidate outcomes C x Q: an untrained candidate decides alike in every fit."""
    return np.broadcast_to(rows[:, None, :], (rows.shape[0], data.plan.n_fits, rows.shape[1]))


# --- the families -------------------------------------------------------------------------------

class SingleFamily:
    """Each technique alone (cost 1)."""

    name = "single"

    def candidates(self, data: DatasetData) -> list[Candidate]:
        return [Candidate(t, self.name, 1, (t,)) for t in data.techniques]

    def decide(self, data: DatasetData, candidates: list[Candidate]) -> np.ndarray:
        return _untrained(data, data.correct()[[data.index(c.techniques)[0] for c in candidates]])

    def transfer(self, train: DatasetData, target: DatasetData, candidate: Candidate) -> np.ndarray:
        return target.correct()[target.index(candidate.techniques)[0]]


class FusionFamily:
    """Score fusion of every subset of 2 or 3 techniques (cost = its size)."""

    name = "fusion"

    def candidates(self, data: DatasetData) -> list[Candidate]:
        return [Candidate("fuse:" + "+".join(s), self.name, len(s), s)
                for k in FUSION_SIZES for s in itertools.combinations(data.techniques, k)]

    def decide(self, data: DatasetData, candidates: list[Candidate]) -> np.ndarray:
        return _untrained(data, np.stack([data.fuse_fixed(data.index(c.techniques)) for c in candidates]))

    def transfer(self, train: DatasetData, target: DatasetData, candidate: Candidate) -> np.ndarray:
        return target.fuse_fixed(target.index(candidate.techniques))


class VotingFamily:
    """The five voting schemes of docs/methods.md §6 over every technique (cost = their number)."""

    name = "voting"

    def candidates(self, data: DatasetData) -> list[Candidate]:
        if len(data.techniques) < 2:
            return []
        return [Candidate(f"vote:{s}", self.name, len(data.techniques), tuple(data.techniques))
                for s in THESIS_SCHEMES]

    def _outcomes(self, data: DatasetData) -> dict[str, np.ndarray]:
        def make() -> dict[str, np.ndarray]:
            rows = vote_decisions(data.engine, data.dataset, data.techniques, list(THESIS_SCHEMES), VoteSettings())
            out = {}
            for scheme in THESIS_SCHEMES:
                part = rows.filter(pl.col("scheme") == scheme).sort("query_id")
                full = np.zeros(data.query_ids.size, dtype=bool)
                full[np.searchsorted(data.query_ids, part["query_id"].to_numpy())] = part["correct"].to_numpy()
                out[scheme] = full
            return out
        return data.cached("votes", make)  # type: ignore[return-value]

    def decide(self, data: DatasetData, candidates: list[Candidate]) -> np.ndarray:
        votes = self._outcomes(data)
        return _untrained(data, np.stack([votes[c.name.split(":", 1)[1]] for c in candidates]))

    def transfer(self, train: DatasetData, target: DatasetData, candidate: Candidate) -> np.ndarray:
        if candidate.techniques != tuple(target.techniques):
            raise VprError(f"{candidate.name} votes with {len(candidate.techniques)} techniques; the target has "
                           f"{len(target.techniques)}")
        return self._outcomes(target)[candidate.name.split(":", 1)[1]]


def _runs_correct(prepared: Prepared, runs: list[list[str]]) -> np.ndarray:
    """R x Q: every SwitchHit run (ordered lists) decided at once (analytics/switchhit.decide)."""
    rows = decide(prepared, runs_frame(runs), SWITCHHIT).sort("run", "query_id")
    return rows["correct"].to_numpy().astype(bool).reshape(len(runs), prepared.query_ids.size)


def _transfer_split(train: DatasetData, target: DatasetData,
                    values: list[pl.DataFrame]) -> tuple[pl.DataFrame, pl.DataFrame, pl.DataFrame, int]:
    """One model trained on every query of `train` and deciding every query of `target`: the two
    datasets' per-query rows `values` in one frame, the target's query ids shifted past the
    training ones, with the (model, query_id) training and test frames and the shift."""
    shift = int(train.query_ids.max()) + 1
    moved = values[1].with_columns((pl.col("query_id") + shift).cast(values[0]["query_id"].dtype))
    training = pl.DataFrame({"model": np.zeros(train.query_ids.size, np.int32),
                             "query_id": train.query_ids.astype(np.int32)})
    test = pl.DataFrame({"model": np.zeros(target.query_ids.size, np.int32),
                         "query_id": (target.query_ids + shift).astype(np.int32)})
    return pl.concat([values[0], moved], how="vertical_relaxed"), training, test, shift


def _transfer_prepared(train: DatasetData, target: DatasetData, techniques: list[str]) -> Prepared:
    """SwitchHit evidence trained on every query of `train`, deciding every query of `target`: both
    datasets' evidence values in one pipeline, the target's query ids shifted past the training ones."""
    config = SWITCHHIT.evidence_config()
    values, training, test, shift = _transfer_split(train, target, [
        train.engine.sql("evidence/values", dataset=ds.dataset, techniques=techniques, evidence=config.evidence)
        for ds in (train, target)])
    with train.engine.pipeline("recommend_transfer") as p:
        _, query_step = add_evidence_steps(p, train.dataset, techniques, config, training, test, values=values)
        queries = p.fetch_one(query_step)
    queries = queries.rename({"model": "fold"}).with_columns((pl.col("query_id") - shift).cast(pl.Int32))
    return ranking_keys(train.engine, queries, SWITCHHIT)


class SwitchHitFamily:
    """SwitchHit (defaults of docs/methods.md §4) over every 3-subset, each member as primary (cost 3)."""

    name = "switchhit"

    def candidates(self, data: DatasetData) -> list[Candidate]:
        out = []
        for subset in itertools.combinations(data.techniques, SWITCHHIT_SIZE):
            for primary in subset:
                run = (primary, *[t for t in subset if t != primary])
                out.append(Candidate("switchhit:" + ">".join(run), self.name, len(run), run))
        return out

    def decide(self, data: DatasetData, candidates: list[Candidate]) -> np.ndarray:
        runs = [list(c.techniques) for c in candidates]
        return np.stack([_runs_correct(prep, runs) for prep in data.prepared()], axis=1)

    def transfer(self, train: DatasetData, target: DatasetData, candidate: Candidate) -> np.ndarray:
        prep = _transfer_prepared(train, target, list(candidate.techniques))
        return _runs_correct(prep, [list(candidate.techniques)])[0]


class SwitchFuseFamily:
    """SwitchFuse with the units file (docs/methods.md §5), when every unit keeps a technique of the
    dataset; cost = the techniques of the units. Each unit's SwitchHit reuses the fits' evidence."""

    name = "switchfuse"

    def __init__(self, units: list[Unit] | None = None, source: str = "units file") -> None:
        if units is None:
            units, source = load_units(None)
        self.units, self.source = units, source

    def _resolved(self, data: DatasetData) -> list[Unit] | None:
        try:
            units, notes = resolve_units(self.units, data.techniques, self.source)
        except VprError as exc:
            note = f"switchfuse left out of {data.dataset}: {exc}"
            if note not in data.notes:
                data.notes.append(note)
            return None
        for n in notes:
            if n not in data.notes:
                data.notes.append(f"switchfuse on {data.dataset}: {n}")
        return units

    def candidates(self, data: DatasetData) -> list[Candidate]:
        units = self._resolved(data)
        if units is None:
            return []
        return [Candidate("switchfuse", self.name, len(union_techniques(units)), tuple(union_techniques(units)))]

    def _correct(self, data: DatasetData, prepared: Prepared, units: list[Unit]) -> np.ndarray:
        rows = decide(prepared, runs_frame([list(u.techniques) for u in units]), SWITCHHIT).sort("run", "query_id")
        chosen = rows["chosen"].replace_strict({t: i for i, t in enumerate(data.techniques)},
                                               return_dtype=pl.Int64).to_numpy().reshape(len(units), -1)
        mask = np.zeros((len(data.techniques), data.query_ids.size), dtype=bool)
        mask[chosen, np.arange(data.query_ids.size)[None, :]] = True
        return data.fuse_per_query(mask)

    def decide(self, data: DatasetData, candidates: list[Candidate]) -> np.ndarray:
        units = self._resolved(data)
        assert units is not None and len(candidates) == 1
        return np.stack([self._correct(data, prep, units) for prep in data.prepared()])[None]

    def transfer(self, train: DatasetData, target: DatasetData, candidate: Candidate) -> np.ndarray:
        units = self._resolved(target)
        if units is None:
            raise VprError(f"switchfuse cannot run on {target.dataset}")
        prep = _transfer_prepared(train, target, union_techniques(units))
        return self._correct(target, prep, units)


class MpfFamily:
    """MPF (docs/methods.md §5): fuse the `mpf_size` techniques with the most correct training
    queries (ties: id ascending), chosen by the SQL fusion/mpf_selection per model; cost = mpf_size."""

    name = "mpf"

    def candidates(self, data: DatasetData) -> list[Candidate]:
        size = MpfSettings.mpf_size
        if len(data.techniques) <= size:  # it would fuse every technique: the fixed fusion of all, or one technique
            return []
        return [Candidate("mpf", self.name, size, tuple(data.techniques))]

    def decide(self, data: DatasetData, candidates: list[Candidate]) -> np.ndarray:
        plan = data.plan
        size = candidates[0].cost
        mask = np.zeros((plan.n_fits, len(data.techniques), data.query_ids.size), dtype=bool)
        # outer folds over every query: the choice for fold f is trained on fit f's training queries,
        # and the same choices decide fit F (its outer cross-validation)
        outer = pl.DataFrame({"query_id": data.query_ids.astype(np.int32), "fold": plan.outer})
        for row in fusion.mpf_choice(data.engine, data.dataset, data.techniques, outer, size=size).iter_rows(named=True):
            t, f = data.index([row["technique"]])[0], int(row["fold"])
            mask[f, t, plan.outer == f] = True
            mask[plan.n_folds, t, plan.outer == f] = True
        for f in range(plan.n_folds):  # inner cross-validation inside fit f's training queries
            train = plan.training(f)
            inner = pl.DataFrame({"query_id": data.query_ids[train].astype(np.int32), "fold": plan.inner[f, train]})
            for row in fusion.mpf_choice(data.engine, data.dataset, data.techniques, inner,
                                         size=size).iter_rows(named=True):
                t = data.index([row["technique"]])[0]
                mask[f, t, plan.inner[f] == int(row["fold"])] = True
        return np.stack([data.fuse_per_query(mask[f]) for f in range(plan.n_fits)])[None]

    def transfer(self, train: DatasetData, target: DatasetData, candidate: Candidate) -> np.ndarray:
        counts = train.correct().sum(axis=1)
        order = np.lexsort((np.arange(len(train.techniques)), -counts))[:candidate.cost]  # ties: id ascending
        return target.fuse_fixed(target.index([train.techniques[i] for i in order]))


def _argmax_correct(p: np.ndarray, correct: np.ndarray, subsets: np.ndarray) -> np.ndarray:
    """S x Q: the selection over each subset (S x k technique indices, input order) answering with
    the member of highest p (ties: input order, argmax's first maximum), correct or not."""
    chosen = np.take_along_axis(subsets[:, :, None], p[subsets].argmax(axis=1)[:, None, :], axis=1)[:, 0]
    return correct[chosen, np.arange(p.shape[1])[None, :]]


class SelectionFamily:
    """Calibrated selection (docs/methods.md §12: argmax, the default estimator, isotonic calibration)
    over every subset of 2 or 3 techniques (cost = its size). Each technique's calibrator is fitted
    once per model of the plan (analytics/calibration.py), on that model's training queries only,
    and shared by every subset."""

    name = "selection"

    def candidates(self, data: DatasetData) -> list[Candidate]:
        if SELECT.estimator == "auto" or SELECT.mode != "argmax":
            raise VprError("the recommendation's selection family uses argmax with one estimator")
        return [Candidate("select:" + "+".join(s), self.name, len(s), s)
                for k in SELECT_SIZES for s in itertools.combinations(data.techniques, k)]

    def _p(self, data: DatasetData) -> list[np.ndarray]:
        def make() -> list[np.ndarray]:
            training, test, width = data.model_frames()
            rows = calibrated(data.engine, data.dataset, data.techniques, SELECT.evidence_settings(SELECT.estimator),
                              training, test).with_columns((pl.col("model") // width).alias("fit"))
            return [rows.filter(pl.col("fit") == f).sort("technique", "query_id")["p"].to_numpy()
                    .reshape(len(data.techniques), data.query_ids.size) for f in range(data.plan.n_fits)]
        return data.cached("selection_p", make)  # type: ignore[return-value]

    def decide(self, data: DatasetData, candidates: list[Candidate]) -> np.ndarray:
        subsets = [np.array([data.index(c.techniques) for c in candidates if c.cost == k], dtype=np.int64)
                   for k in SELECT_SIZES]
        out = np.zeros((len(candidates), data.plan.n_fits, data.query_ids.size), dtype=bool)
        where = {c.name: i for i, c in enumerate(candidates)}
        for f, p in enumerate(self._p(data)):
            for k, idx in zip(SELECT_SIZES, subsets, strict=True):
                if idx.size:
                    rows = [where[c.name] for c in candidates if c.cost == k]
                    out[rows, f] = _argmax_correct(p, data.correct(), idx)
        return out

    def transfer(self, train: DatasetData, target: DatasetData, candidate: Candidate) -> np.ndarray:
        evidence = SELECT.evidence_settings(SELECT.estimator)
        if evidence.calibration != "isotonic":
            raise VprError("the selection family transfers isotonic calibrators only")
        techs = list(candidate.techniques)
        values, training, test, _ = _transfer_split(
            train, target, [estimator_values(ds.engine, ds.dataset, techs, evidence.evidence) for ds in (train, target)])
        rows = isotonic_calibrated(values, training, test)
        p = rows.sort("technique", "query_id")["p"].to_numpy().reshape(len(techs), target.query_ids.size)
        correct = target.correct()[target.index(sorted(techs))]
        return _argmax_correct(p, correct, np.arange(len(techs))[None, :])[0]


FAMILIES: dict[str, Callable[[], object]] = {
    "single": SingleFamily, "fusion": FusionFamily, "voting": VotingFamily, "selection": SelectionFamily,
    "switchhit": SwitchHitFamily, "switchfuse": SwitchFuseFamily, "mpf": MpfFamily,
}
"""The registry: family name -> a constructor of the family (analytics/recommend.Family)."""


def parse_families(text: str) -> list[str]:
    """Family names from "all" or a comma list, in registry order; unknown names raise VprError."""
    parts = [p.strip().lower() for p in text.split(",") if p.strip()]
    if not parts:
        raise VprError(f"--families: no family given; choose all or some of {', '.join(FAMILIES)}")
    wanted: set[str] = set()
    for part in parts:
        if part == "all":
            wanted |= set(FAMILIES)
        elif part in FAMILIES:
            wanted.add(part)
        else:
            raise VprError(f"--families: unknown family {part!r}; choose all or some of {', '.join(FAMILIES)}")
    if "single" not in wanted:
        wanted.add("single")  # the baseline "best single" needs the techniques
    return [f for f in FAMILIES if f in wanted]


def _family(name: str, settings: RecommendSettings) -> Family:
    if name == "switchfuse":
        units, source = load_units(settings.units)
        return SwitchFuseFamily(units, source)
    return FAMILIES[name]()  # type: ignore[return-value]


def grid(data: DatasetData, families: list[str],
         progress: Callable[[str], None] | None = None) -> tuple[list[Candidate], np.ndarray]:
    """Every candidate of `families` within the budget and correct[c, fit, q] (analytics/recommend.py)."""
    max_cost = data.settings.max_cost
    cands: list[Candidate] = []
    blocks: list[np.ndarray] = []
    for name in families:
        family = _family(name, data.settings)
        mine = [c for c in family.candidates(data) if max_cost is None or c.cost <= max_cost]
        if mine:
            blocks.append(np.asarray(family.decide(data, mine), dtype=bool))
            cands += mine
        if progress is not None:
            progress(name)
    if not cands:
        raise VprError(f"--max-cost {max_cost}: no candidate is that cheap")
    return cands, np.concatenate(blocks, axis=0)


def recommend(engine: Engine, dataset: str, settings: RecommendSettings, *, train_dataset: str | None = None,
              techniques: list[str] | None = None,
              progress: Callable[[str], None] | None = None) -> Recommendation:
    """`vpr recommend` (docs/methods.md §14): the nested-CV recommendation for `dataset` (over
    `techniques`, default all of it), or with `train_dataset` the pick selected and fitted on all
    of it, evaluated on `dataset`."""
    settings.validate()
    families = parse_families(settings.families)
    if train_dataset is None or train_dataset == dataset:
        data = load_data(engine, dataset, settings, techniques)
        cands, correct = grid(data, families, progress)
        return evaluate_nested(dataset, settings, data.plan, cands, correct, families, data.notes)
    target_have = set(catalog.dataset_techniques(engine, dataset))
    if techniques is not None:
        target_have &= set(techniques)
    if not target_have:
        raise VprError(f"dataset {dataset!r} has no techniques in the lake (ingest it first)")
    train_have = set(catalog.dataset_techniques(engine, train_dataset))
    if not train_have:
        raise VprError(f"--train-dataset {train_dataset!r} has no techniques in the lake (ingest it first)")
    shared = sorted(train_have & target_have)
    if not shared:
        raise VprError(f"--train-dataset {train_dataset}: no technique id in common with {dataset}")
    train = load_data(engine, train_dataset, settings, shared)
    target = load_data(engine, dataset, settings, shared)
    notes = train.notes
    left = sorted((train_have | target_have) - set(shared))
    if left:
        notes.append(f"only the {len(shared)} technique(s) both datasets hold are candidates; left out: {', '.join(left)}")
    cands, correct = grid(train, families, progress)
    by_family = {name: _family(name, settings) for name in families}
    k = train.plan.n_folds
    rec = evaluate_transfer(dataset, train_dataset, settings, cands, correct[:, k].sum(axis=1),
                            int(train.query_ids.size), target.query_ids,
                            lambda c: by_family[c.family].transfer(train, target, c), families, notes)
    notes += [n for n in target.notes if n not in notes]
    return rec
