"""Writing techniques derived from the lake's own (sequence matching, docs/methods.md §13) as an ingest would.

A derived technique's matrix goes through the ingest's own writers (ingest/core.py
`check_matrix`, `write_scores` with its score_stats, `write_outcomes`, the `techniques`
row), so it is a technique like any other for every analysis. Every derived technique of
one call is written in ONE transaction: the matrices are computed one at a time inside it
(`compute(name)`), staged, and dropped, so memory holds one Q x R float32 matrix at a time.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..engine import Engine
from ..errors import VprError
from ..lake import Lake, tables_with_dataset
from ..schema import schema
from .core import (
    TechniqueMatrix,
    check_matrix,
    existing_ground_truth,
    stored_names,
    technique_row_table,
    write_outcomes,
    write_scores,
)


@dataclass
class DerivedReport:
    dataset: str
    techniques: list[str]
    replaced: list[str]  # of `techniques`, those the lake held before
    rows: dict[str, int]
    dropped_results: bool  # the dataset's stored results were dropped (a replaced technique changed)


def technique_tables() -> list[str]:
    """The non-result tables partitioned by (dataset, technique): what a technique owns."""
    return [t for t in tables_with_dataset()
            if schema(t).kind != "result" and tuple(schema(t).partition_by) == ("dataset", "technique")]


def same_scores(lake: Lake, dataset: str, technique: str, sim: np.ndarray) -> bool:
    """Whether the lake stores exactly the matrix `sim` (every cell, bit for bit) for the technique."""
    with Engine(lake.root) as eng:
        rows = eng.query("SELECT query_id, ref_id, similarity FROM scores WHERE dataset = $d AND technique = $t",
                         {"d": dataset, "t": technique})
    if rows.height != sim.size:
        return False
    held = np.full(sim.shape, np.nan, dtype=np.float32)
    held[rows["query_id"].to_numpy(), rows["ref_id"].to_numpy()] = rows["similarity"].to_numpy()
    return bool(np.array_equal(held, sim))


def write_derived(lake: Lake, dataset: str, names: list[str], compute: Callable[[str], TechniqueMatrix], *,
                  replace: bool = False, wait: bool = True, progress: bool = True) -> DerivedReport:
    """Add the techniques `names` (ids) to `dataset`, each computed by `compute(name)`, in one transaction.

    A name the dataset already holds is refused unless `replace` (then everything the lake
    stores under it is replaced). New techniques leave the dataset's stored results as they
    are (no result includes a technique that did not exist); replacing a technique by a
    different matrix drops them all, as an ingest does, since some may include it; replacing
    it by the very same matrix (a rerun) keeps them.
    """
    if len(set(names)) != len(names):
        raise VprError(f"technique {next(n for n in names if names.count(n) > 1)} is asked for more than once")
    with lake.transaction(wait=wait) as tx:
        gt = existing_ground_truth(lake, dataset)
        stored = stored_names(lake, dataset)
        if gt is None or stored is None:
            raise VprError(f"dataset {dataset} is not in the lake (see `vpr datasets`)")
        held = [n for n in names if n in stored.techniques]
        if held and not replace:
            raise VprError(f"dataset {dataset} already holds technique {held[0]}; pass --replace to replace it")
        for name in names:
            for table in technique_tables():
                tx.replace(table, dataset=dataset, technique=name)
        made, changed = [], False
        for name in names:
            m = compute(name)
            if m.technique != name:
                raise VprError(f"internal: computed technique {m.technique!r} for {name!r}")
            sim = check_matrix(m, gt)
            if name in held and not changed:
                changed = not same_scores(lake, dataset, name, sim)
            write_scores(tx, dataset, m, sim, progress=progress)
            write_outcomes(tx, dataset, m, sim, gt)
            m.similarity = np.empty((0, sim.shape[1]), dtype=np.float32)  # staged: keep only the provenance
            del sim
            made.append(m)
        results = [t for t in tables_with_dataset() if schema(t).kind == "result"]
        dropped = changed and any(lake.has_partition(t, dataset=dataset) for t in results)
        if changed:
            for table in results:
                tx.replace(table, dataset=dataset)
        tx.write("techniques", technique_row_table(dataset, made, names), origin=made[0].source if made else "")
        rows = dict(tx.rows)
    return DerivedReport(dataset, names, held, rows, dropped)
