"""`vpr seqmatch`: sequence techniques <T>_seq<L> (docs/methods.md §13), computed in SQL and stored
as an ingest would store them; or, with --sweep, their R@1 per length, stored nowhere."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import polars as pl

from ..analytics import sequence
from ..engine import Engine
from ..errors import VprError
from ..ingest.core import TechniqueMatrix, existing_ground_truth
from ..ingest.derived import DerivedReport, write_derived
from ..ingest.top_k import outcomes_table
from ..lake import Lake
from ..settings import SeqMatchSettings

SOURCE = "seqmatch"
SWEEP_COLUMNS = ["technique", "length", "sequence_technique", "n_queries", "n_correct", "r_at_1",
                 "single_frame_r_at_1", "delta"]


@dataclass(frozen=True)
class Job:
    """One sequence technique to compute: `name` = `source`_seq`length`."""

    name: str
    source: sequence.SequenceSource
    length: int


def plan(engine: Engine, dataset: str, techniques: list[str], settings: SeqMatchSettings) -> list[Job]:
    """Every (technique, length) asked for, each checked before anything is computed."""
    settings.validate()
    if not techniques:
        raise VprError("--techniques: give at least one technique")
    twice = [t for t in techniques if techniques.count(t) > 1]
    if twice:
        raise VprError(f"--techniques: {twice[0]} is given more than once")
    sources = [sequence.check_sequence_source(engine, dataset, t) for t in techniques]
    return [Job(sequence.sequence_name(s.technique, n), s, n) for s in sources for n in settings.lengths()]


def params_of(job: Job, settings: SeqMatchSettings) -> dict[str, object]:
    """What the `techniques` row records of a sequence technique (its `params` JSON)."""
    return {"method": "sequence matching (docs/methods.md §13)", "source_technique": job.source.technique,
            "length": job.length, "velocities": list(settings.velocity_values()), "normalise": settings.normalise}


def compute(engine: Engine, job: Job, settings: SeqMatchSettings) -> TechniqueMatrix:
    start = time.perf_counter()
    sim = sequence.seq_matrix(engine, job.source, job.length, settings.velocity_values(), settings.normalise)
    return TechniqueMatrix(
        technique=job.name, similarity=sim, source=f"{SOURCE} {job.source.technique}",
        descriptor=f"sequence matching of {job.source.technique} (L = {job.length}, velocities "
                   f"{settings.velocities}, {settings.normalise}; docs/methods.md §13)",
        match_seconds=time.perf_counter() - start, params=params_of(job, settings),
        soft_masked=job.source.soft_masked)


@dataclass
class SeqMatchRun:
    report: DerivedReport
    summary: pl.DataFrame  # SWEEP_COLUMNS, from the stored outcomes


def run_seqmatch(engine: Engine, lake: Lake, dataset: str, techniques: list[str],
                 settings: SeqMatchSettings = SeqMatchSettings(), *, replace: bool = False, wait: bool = True,
                 progress: bool = True) -> SeqMatchRun:
    """Store <T>_seq<L> for every technique and length asked, all in one transaction; the summary
    (R@1 of each against its source's) is read back from the stored outcomes."""
    jobs = {j.name: j for j in plan(engine, dataset, techniques, settings)}
    report = write_derived(lake, dataset, list(jobs), lambda name: compute(engine, jobs[name], settings),
                           replace=replace, wait=wait, progress=progress)
    engine.refresh()
    r1 = single_frame(engine, dataset)
    rows = [summary_row(job, *r1[job.name], r1.get(job.source.technique, (0, 0))[1] or None)
            for job in jobs.values()]
    return SeqMatchRun(report, summary_frame(rows))


def single_frame(engine: Engine, dataset: str) -> dict[str, tuple[int, int]]:
    """(n_queries, n_correct) of every technique of the dataset, from its stored outcomes."""
    rows = engine.query("SELECT technique, count(*) AS n, count(*) FILTER (WHERE correct) AS c FROM outcomes "
                        "WHERE dataset = $d GROUP BY technique", {"d": dataset})
    return {t: (int(n), int(c)) for t, n, c in rows.select("technique", "n", "c").rows()}


def summary_row(job: Job, n_queries: int, n_correct: int, base_correct: int | None) -> dict[str, object]:
    r1 = n_correct / n_queries
    b = None if base_correct is None else base_correct / n_queries
    return {"technique": job.source.technique, "length": job.length, "sequence_technique": job.name,
            "n_queries": n_queries, "n_correct": n_correct, "r_at_1": r1,
            "single_frame_r_at_1": b, "delta": None if b is None else r1 - b}


def summary_frame(rows: list[dict[str, object]]) -> pl.DataFrame:
    return pl.DataFrame(rows, schema={"technique": pl.Utf8, "length": pl.Int64, "sequence_technique": pl.Utf8,
                                      "n_queries": pl.Int64, "n_correct": pl.Int64, "r_at_1": pl.Float64,
                                      "single_frame_r_at_1": pl.Float64, "delta": pl.Float64})


def run_sweep(engine: Engine, lake: Lake, dataset: str, techniques: list[str],
              settings: SeqMatchSettings = SeqMatchSettings()) -> pl.DataFrame:
    """R@1 (docs/methods.md §1: top-1 in GT(q), over all queries) of every technique and length
    asked, against the technique's single-frame R@1 (its stored outcomes); nothing is stored."""
    jobs = plan(engine, dataset, techniques, settings)
    gt = existing_ground_truth(lake, dataset)
    assert gt is not None  # plan checked the dataset
    base = single_frame(engine, dataset)
    rows = []
    for job in jobs:
        sim = sequence.seq_matrix(engine, job.source, job.length, settings.velocity_values(), settings.normalise)
        correct = outcomes_table(sim, gt.query_ids, gt.ref_ids).column("correct").to_numpy(zero_copy_only=False)
        del sim
        b = base.get(job.source.technique)
        rows.append(summary_row(job, len(correct), int(np.count_nonzero(correct)), None if b is None else b[1]))
    return summary_frame(rows)
