"""Writing one dataset's GT and technique similarity matrices into the lake, atomically.

Every ingest front end (VPR-Bench trees, matrix files, descriptors, images) ends here.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

import numpy as np
import pyarrow as pa

from ..engine import Engine
from ..errors import VprError
from ..faults import checkpoint
from ..lake import Lake, Transaction, tables_with_dataset
from ..progress import Progress
from ..schema import schema
from ..slug import slugify
from .ground_truth import GroundTruth
from .protocol import Protocol
from .top_k import check_top_k, outcomes_table, score_stats_table, top_k_tables

CORE_TABLES = ("datasets", "ground_truth", "techniques", "scores", "outcomes")


@dataclass
class TechniqueMatrix:
    """One technique's Q x R similarity matrix (larger is more similar) and its provenance."""

    technique: str
    similarity: np.ndarray
    source: str
    descriptor: str
    encode_seconds: float | None = None
    match_seconds: float | None = None
    params: dict[str, Any] = field(default_factory=dict)
    soft_masked: bool | None = None  # GTsoft-only pairs set to the matrix minimum (--gt-soft mask)


@dataclass
class IngestReport:
    dataset: str
    n_queries: int
    n_refs: int
    techniques: list[str]
    rows: dict[str, int]
    notes: list[str]


def check_matrix(m: TechniqueMatrix, gt: GroundTruth) -> np.ndarray:
    """The matrix as float32 after shape and finiteness checks against the GT."""
    sim = np.asarray(m.similarity)
    where = f"{m.source} (technique {m.technique})"
    if sim.ndim != 2:
        raise VprError(f"{where}: similarity must be a 2-D Q x R matrix, got shape {sim.shape}")
    if sim.shape != (gt.n_queries, gt.n_refs):
        raise VprError(
            f"{where}: matrix is {sim.shape[0]} x {sim.shape[1]} but the ground truth has "
            f"{gt.n_queries} queries and {gt.n_refs} references"
        )
    if not np.issubdtype(sim.dtype, np.number) or np.issubdtype(sim.dtype, np.complexfloating):
        raise VprError(f"{where}: similarity must be real numbers, got dtype {sim.dtype}")
    with np.errstate(over="ignore", invalid="ignore"):  # beyond float32's range becomes inf, refused below
        sim32 = sim.astype(np.float32, copy=False)
    finite = np.isfinite(sim32)
    if not finite.all():
        q, r = np.argwhere(~finite)[0]
        raise VprError(f"{where}: {int((~finite).sum())} NaN or infinite score(s), first at query {q}, ref {r} ({sim32[q, r]})")
    return sim32


def counted(batches: Iterator[pa.Table], bar: Progress, n_refs: int) -> Iterator[pa.Table]:
    """`batches` as they are, counting the queries each holds on `bar`."""
    for batch in batches:
        yield batch
        bar.update(batch.num_rows // max(n_refs, 1))


def scores_batches(sim: np.ndarray, rows_per_batch: int = 1 << 22) -> Iterator[pa.Table]:
    """`scores_table` in slices of whole queries, so the id columns never exist for the whole matrix."""
    step = max(1, rows_per_batch // max(sim.shape[1], 1))
    for lo in range(0, sim.shape[0], step):
        yield scores_table(sim[lo:lo + step], first_query=lo)


def scores_table(sim: np.ndarray, first_query: int = 0) -> pa.Table:
    """The file columns of `scores` for matrix rows `first_query`.. (partition columns go separately)."""
    q, r = sim.shape
    return pa.table({
        "query_id": pa.array(np.repeat(np.arange(first_query, first_query + q, dtype=np.int32), r)),
        "ref_id": pa.array(np.tile(np.arange(r, dtype=np.int32), q)),
        "similarity": pa.array(sim.reshape(-1)),
    })


def _technique_row(dataset: str, m: TechniqueMatrix, name: str, top_k: int | None = None) -> dict[str, Any]:
    return {
        "dataset": dataset,
        "technique": m.technique,
        "name": name,
        "source": m.source,
        "descriptor": m.descriptor,
        "encode_seconds": m.encode_seconds,
        "match_seconds": m.match_seconds,
        "params": json.dumps(m.params, sort_keys=True, default=str),
        "top_k": top_k,
        "soft_masked": m.soft_masked,
    }


def _dataset_rows(lake: Lake, dataset: str, *queries: str) -> list[Any] | None:
    """Each query's rows (polars frames) for dataset `dataset` ($d), None when the lake does not hold it."""
    if not lake.has_partition("datasets", dataset=dataset):
        return None
    with Engine(lake.root) as eng:
        return [eng.query(q, {"d": dataset}) for q in queries]


def existing_ground_truth(lake: Lake, dataset: str) -> GroundTruth | None:
    rows = _dataset_rows(lake, dataset, "SELECT n_queries, n_refs FROM datasets WHERE dataset = $d",
                         "SELECT query_id, ref_id FROM ground_truth WHERE dataset = $d")
    if rows is None or rows[0].height != 1:
        return None
    meta, pairs = rows
    return GroundTruth.from_pairs(pairs["query_id"].to_numpy(), pairs["ref_id"].to_numpy(),
                                  int(meta["n_queries"][0]), int(meta["n_refs"][0]), kind="lake", source=str(lake.root))


@dataclass
class StoredNames:
    """The original names the lake stores next to a dataset's id and its techniques' ids (None: older files)."""

    dataset: str | None
    techniques: dict[str, str | None]


def stored_names(lake: Lake, dataset: str) -> StoredNames | None:
    """The names stored for dataset id `dataset`, None when the lake does not hold it."""
    rows = _dataset_rows(lake, dataset, "SELECT name FROM datasets WHERE dataset = $d",
                         "SELECT technique, name FROM techniques WHERE dataset = $d")
    if rows is None:
        return None
    meta, techs = rows
    name = meta["name"][0] if meta.height == 1 else None
    return StoredNames(name, dict(zip(techs["technique"].to_list(), techs["name"].to_list(), strict=True)))


def technique_ids(names: list[str]) -> list[str]:
    """The id of each technique name; two names giving one id are refused, both named."""
    ids: dict[str, str] = {}
    for name in names:
        tid = slugify(name, "technique")
        if tid in ids:
            if ids[tid] == name:
                raise VprError(f"technique {name!r} is given more than once")
            raise VprError(f"technique names {ids[tid]!r} and {name!r} both give the id {tid}; rename one of them")
        ids[tid] = name
    return list(ids)


def check_names(lake: Lake, dataset_name: str, technique_names: list[str], *, replace: bool,
                keeps_dataset: bool) -> bool:
    """Refuse a name whose id the lake holds for a different original name (unless `replace`).

    The dataset's name is always checked; a technique's only when the dataset is kept
    (its namesake would be replaced). Returns True when, with `replace`, the dataset id is
    taken over from another name: then the whole dataset is replaced.
    """
    dataset = slugify(dataset_name, "dataset")
    stored = stored_names(lake, dataset)
    if stored is None:
        return False
    if stored.dataset is not None and stored.dataset != dataset_name:
        if not replace:
            raise VprError(f"dataset name {dataset_name!r} gives the id {dataset}, which lake {lake.root} holds for "
                           f"dataset {stored.dataset!r}; give that name to add to it, pass --replace to replace it, "
                           "or choose another name")
        return True
    if keeps_dataset:
        for name in technique_names:
            tid = slugify(name, "technique")
            old = stored.techniques.get(tid)
            if old is not None and old != name and not replace:
                raise VprError(f"technique name {name!r} gives the id {tid}, which dataset {dataset} holds for "
                               f"technique {old!r}; pass --replace to replace it, or choose another name")
    return False


def ingest(
    lake: Lake,
    dataset: str,
    gt: GroundTruth,
    techniques: list[TechniqueMatrix],
    *,
    source: str,
    replace_dataset: bool = True,
    wait: bool = True,
    notes: list[str] | None = None,
    top_k: int | None = None,
    progress: bool = True,
    replace_names: bool = False,
    protocol: Protocol | None = None,
    positions: pa.Table | None = None,
) -> IngestReport:
    """Write `gt` and every technique's matrix as dataset `dataset`, all or nothing.

    `dataset` and each technique's name are stored as given next to their ids (slugs). A
    name whose id the lake holds for a different name is refused unless `replace_names`
    (see `check_names`); two techniques whose names give one id are refused.

    With `replace_dataset`, everything the lake held for the dataset (results included)
    is replaced. Otherwise the techniques are added to (or replace their namesakes in) an
    existing dataset, whose GT must be identical; results of that dataset are dropped,
    since they were computed without the new techniques.

    With `top_k` = K, `scores` keeps only each query's K best refs (similarity desc, ties to
    the lowest ref id); outcomes are still computed from the full matrices (in numpy, in
    blocks of queries: ingest.top_k.outcomes_table), so they are exact.
    `score_stats` (min, max, count of each full vector) is written in both modes.
    `progress`: report long writes on stderr (vpr_analytics/progress.py).

    `protocol` (how the GT was built: variant, tolerance, radius, frame alignment) goes
    into the `datasets` row, the tolerance detected when the GT is exactly "same index
    +- n"; `positions` (rows of the `positions` table) are written in the same transaction.
    Adding techniques to a dataset keeps what its row already says where `protocol` is
    silent, and refuses a different GT variant.
    """
    dataset_name = dataset
    dataset = slugify(dataset_name, "dataset")
    notes = list(notes or [])
    check_top_k(top_k)
    if not techniques:
        raise VprError(f"nothing to ingest into dataset {dataset}: no technique given")
    names = [m.technique for m in techniques]
    ids = technique_ids(names)
    for m, tid in zip(techniques, ids, strict=True):
        m.technique = tid
    matrices = [check_matrix(m, gt) for m in techniques]
    protocol = (protocol or Protocol()).completed(gt)

    with lake.transaction(wait=wait) as tx:
        if check_names(lake, dataset_name, names, replace=replace_names, keeps_dataset=not replace_dataset):
            replace_dataset = True  # --replace: the id is taken over from another dataset name
        if not replace_dataset:
            old = existing_ground_truth(lake, dataset)
            if old is not None and not old.same_pairs(gt):
                raise VprError(
                    f"dataset {dataset} is already in the lake with a different ground truth "
                    f"({old.n_queries} x {old.n_refs}); re-ingest the whole dataset to replace it"
                )
            replace_dataset = old is None
            if old is not None:
                protocol = merged_protocol(lake, dataset, protocol)
        if replace_dataset:
            for table in tables_with_dataset():
                tx.replace(table, dataset=dataset)
        else:
            for table in tables_with_dataset():
                if schema(table).kind == "result":
                    tx.replace(table, dataset=dataset)
            for table in ("datasets", "ground_truth"):
                tx.replace(table, dataset=dataset)
        tx.write("datasets", pa.Table.from_pylist([{
            "dataset": dataset, "name": dataset_name, "n_queries": gt.n_queries, "n_refs": gt.n_refs, "source": source,
            "gt_kind": gt.kind, "ingested_at": datetime.now(UTC), **protocol.row(),
        }]), origin=source)
        if positions is not None:
            tx.replace("positions", dataset=dataset)
            tx.write("positions", positions, origin=source)
        tx.write("ground_truth", gt.to_arrow(dataset), origin=gt.source)
        tx.write("techniques", technique_row_table(dataset, techniques, names, top_k), origin=source)
        for m, sim in zip(techniques, matrices, strict=True):
            write_scores(tx, dataset, m, sim, top_k=top_k, progress=progress)
        checkpoint("ingest.outcomes")
        with Progress(len(techniques), f"{dataset}: outcomes", unit="techniques", enabled=progress) as bar:
            for m, sim in zip(techniques, matrices, strict=True):
                write_outcomes(tx, dataset, m, sim, gt)
                bar.update()
        if top_k is not None:
            if top_k < gt.n_refs:
                notes.append(f"top-K storage: scores keep each query's {top_k} best of {gt.n_refs} references; "
                             f"outcomes come from the full matrices")
        rows = dict(tx.rows)
    return IngestReport(dataset, gt.n_queries, gt.n_refs, ids, rows, notes)


def write_scores(tx: Transaction, dataset: str, m: TechniqueMatrix, sim: np.ndarray, *, top_k: int | None = None,
                 progress: bool = True) -> None:
    """Stage `scores` (full, or each query's `top_k` best) and `score_stats` of one technique's checked matrix."""
    part = {"dataset": dataset, "technique": m.technique}
    with Progress(sim.shape[0], f"{dataset}/{m.technique}: writing scores", unit="queries",
                  enabled=progress) as bar:
        if top_k is None:
            tx.write_batches("scores", counted(scores_batches(sim), bar, sim.shape[1]), origin=m.source,
                             partition=part)
            tx.write("score_stats", score_stats_table(sim), origin=m.source, partition=part)
        else:
            kept, stats = top_k_tables(sim, top_k)
            tx.write("scores", kept, origin=m.source, partition=part)
            tx.write("score_stats", stats, origin=m.source, partition=part)
            bar.update(sim.shape[0])


def write_outcomes(tx: Transaction, dataset: str, m: TechniqueMatrix, sim: np.ndarray, gt: GroundTruth) -> None:
    """Stage `outcomes` of one technique from its full matrix in memory, block by block: the same
    definitions as sql/outcomes/outcomes.sql (which `vpr lake check --outcomes` runs over the
    stored scores to verify them), without a second pass over Q x R rows in a query engine."""
    tx.write("outcomes", outcomes_table(sim, gt.query_ids, gt.ref_ids), origin=m.source,
             partition={"dataset": dataset, "technique": m.technique})


def technique_row_table(dataset: str, techniques: list[TechniqueMatrix], names: list[str],
                        top_k: int | None = None) -> pa.Table:
    """The `techniques` rows of `techniques` (ids set), stored with their given `names`."""
    return pa.Table.from_pylist([_technique_row(dataset, m, name, top_k)
                                 for m, name in zip(techniques, names, strict=True)])


def merged_protocol(lake: Lake, dataset: str, new: Protocol) -> Protocol:
    """`new`, with the dataset's recorded values where `new` has none; a different GT variant is refused."""
    with Engine(lake.root) as eng:
        rows = eng.query("SELECT gt_variant, gt_tolerance, gt_radius, frame_aligned FROM datasets "
                         "WHERE dataset = $d", {"d": dataset}).to_dicts()
    if not rows:
        return new
    old = rows[0]
    if old["gt_variant"] is not None and old["gt_variant"] != new.gt_variant:
        raise VprError(f"dataset {dataset} was ingested with GT variant {old['gt_variant']} (--gt-soft "
                       f"{'mask' if old['gt_variant'] == 'soft_mask' else 'ignore'}); ingest every technique of a "
                       "dataset with the same variant, or the whole dataset again")
    return Protocol(
        new.gt_variant,
        new.gt_tolerance if new.gt_tolerance is not None else old["gt_tolerance"],
        new.gt_radius if new.gt_radius is not None else old["gt_radius"],
        True if (new.frame_aligned or old["frame_aligned"]) else new.frame_aligned,
    )
