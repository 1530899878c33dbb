"""Sequences (docs/methods.md §13): the sequence techniques <T>_seq<L> the lake holds, drawn from
what the commands stored: R@1 against the sequence length per source technique (technique_metrics,
written by `vpr metrics`), the complementarity between a technique and its sequence versions
(complementarity_pairs) and the voting runs whose voters are sequence techniques (vote_summary).
The section is left out when the dataset holds no sequence technique."""

from __future__ import annotations

import json

import polars as pl

from ...settings import MetricsSettings
from .. import charts
from ..data import ReportData
from ..items import Entry

SECTION = ("sequences", "Sequences",
           "Sequence matching averages each technique's normalised scores along the diagonal over L consecutive "
           "frames (the best of the velocities; docs/methods.md §13). The result, <technique>_seq<L>, is a technique "
           "like the others, so complementarity and voting include it.")
SOURCE_PREFIX = "seqmatch "  # the `source` of a sequence technique's techniques row (vpr seqmatch)


def sequence_techniques(data: ReportData, ds: str) -> pl.DataFrame | None:
    """(technique, source_technique, length, velocities, normalise) of the dataset's sequence techniques."""
    rows = data.rows("techniques", ds)
    if rows is None:
        return None
    out = []
    for row in rows.filter(pl.col("source").str.starts_with(SOURCE_PREFIX)).iter_rows(named=True):
        try:
            params = json.loads(row["params"])
        except (TypeError, ValueError):
            continue
        if row["technique"] in data.techniques(ds) and {"source_technique", "length"} <= set(params):
            out.append({"technique": row["technique"], "source_technique": str(params["source_technique"]),
                        "length": int(params["length"]),
                        "velocities": ", ".join(f"{v:g}" for v in params.get("velocities", [])),
                        "normalise": str(params.get("normalise", ""))})
    if not out:
        return None
    return pl.DataFrame(out).sort("source_technique", "length")


def _metrics(data: ReportData, ds: str) -> pl.DataFrame | None:
    return data.rows("technique_metrics", ds, recall_base=MetricsSettings.recall_base)


def length_rows(data: ReportData, ds: str) -> pl.DataFrame | None:
    """Per source technique: L = 1 (the technique itself) and each stored length, with R@1 and R@5."""
    seq = sequence_techniques(data, ds)
    if seq is None:
        return None
    metrics = _metrics(data, ds)
    stored = [] if metrics is None else metrics["technique"].to_list()
    absent = [t for t in [*seq["technique"].to_list(), *seq["source_technique"].unique().to_list()] if t not in stored]
    if absent:
        data.note(f"{ds}: no stored metrics for {', '.join(sorted(set(absent)))}: run `vpr metrics -d {ds}`")
    if metrics is None:
        return None
    singles = seq.select("source_technique").unique().with_columns(
        pl.col("source_technique").alias("technique"), pl.lit(1).alias("length"))
    frame = pl.concat([seq.select("technique", "source_technique", "length"),
                       singles.select("technique", "source_technique", "length")], how="vertical_relaxed")
    frame = frame.join(metrics.select("technique", "accuracy", "r_at_5"), on="technique", how="inner")
    frame = frame.unique(["source_technique", "length"], keep="first").sort("source_technique", "length")
    return frame if frame.height else None


def r1_against_length(data: ReportData, datasets: list[str]):  # noqa: ANN201 - an altair chart
    (ds,) = datasets
    frame = length_rows(data, ds)
    if frame is None:
        return None
    shown = frame.select(pl.col("source_technique").alias("technique"), pl.col("length").alias("value"),
                         pl.col("accuracy").alias("r_at_1"), "r_at_5")
    return charts.recall_sweep(shown, x_title="Sequence length L (frames)", title=f"R@1 against sequence length on {ds}",
                               note="L = 1: the technique itself (single frame)")


def lengths_table(data: ReportData, datasets: list[str]) -> tuple[str, pl.DataFrame] | None:
    (ds,) = datasets
    seq = sequence_techniques(data, ds)
    frame = length_rows(data, ds)
    if seq is None or frame is None:
        return None
    single = frame.filter(pl.col("length") == 1).select("source_technique", pl.col("accuracy").alias("single_r_at_1"))
    table = (seq.join(frame.select("technique", "accuracy", "r_at_5"), on="technique", how="inner")
             .join(single, on="source_technique", how="left")
             .with_columns((pl.col("accuracy") - pl.col("single_r_at_1")).alias("delta"))
             .select("technique", "source_technique", "length", "velocities", "normalise", "single_r_at_1",
                     pl.col("accuracy").alias("r_at_1"), "delta", "r_at_5"))
    return (f"Sequence techniques of {ds}", table) if table.height else None


def complementarity_table(data: ReportData, datasets: list[str]) -> tuple[str, pl.DataFrame, str] | None:
    """The stored complementarity of each technique with its own sequence versions, both ways."""
    (ds,) = datasets
    seq = sequence_techniques(data, ds)
    pairs = data.rows("complementarity_pairs", ds)
    if seq is None or pairs is None:
        return None
    links = pl.concat([seq.select(pl.col("source_technique").alias("primary"), pl.col("technique").alias("secondary")),
                       seq.select(pl.col("technique").alias("primary"), pl.col("source_technique").alias("secondary"))])
    frame = pairs.join(links, on=["primary", "secondary"], how="inner").sort("primary", "secondary")
    if not frame.height:
        return None
    return (f"A technique and its sequence versions on {ds}",
            frame.select("primary", "secondary", "both_correct", "primary_only", "secondary_only", "both_wrong",
                         "complementarity"),
            "C_BA = T / (T + F): of the queries the primary gets wrong, the share the secondary gets right "
            "(docs/methods.md §2; vpr complementarity)")


def voting_table(data: ReportData, datasets: list[str]) -> list | None:
    """Stored voting runs whose voters are all sequence techniques (vpr vote -t <T>_seq<L>,...)."""
    (ds,) = datasets
    seq = sequence_techniques(data, ds)
    summary = data.rows("vote_summary", ds)
    if seq is None or summary is None:
        return None
    names = seq["technique"].to_list()
    summary = summary.filter(pl.col("techniques").list.eval(pl.element().is_in(names)).list.all())
    out = []
    for run in summary["run"].unique().sort().to_list():
        rows = summary.filter(pl.col("run") == run).sort("scheme")
        voters = ", ".join(rows["techniques"][0])
        out.append((f"Voting among sequence techniques on {ds}",
                    rows.select("scheme", "n_queries", "n_correct", "accuracy", "accuracy_low", "accuracy_high",
                                "auc_pr"), f"voters: {voters}"))
    return out or None


ENTRIES = [
    Entry("r1-vs-length", "sequences", "R@1 against sequence length per source technique (technique_metrics)",
          r1_against_length),
    Entry("sequence-table", "sequences", "Sequence techniques: R@1 against the single-frame technique",
          lengths_table, kind="table"),
    Entry("sequence-complementarity", "sequences", "Complementarity of a technique and its sequence versions",
          complementarity_table, kind="table"),
    Entry("sequence-voting", "sequences", "Voting among sequence techniques (vote_summary)", voting_table,
          kind="table"),
]
