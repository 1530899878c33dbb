"""Writing analysis results to the lake's result tables (declared in data_schema/ with kind = "result")."""

from __future__ import annotations

import polars as pl
import pyarrow as pa

from .errors import VprError
from .faults import checkpoint
from .lake import Lake
from .schema import schema

Result = tuple[str, pl.DataFrame | pa.Table, dict[str, str]]  # (table, data, partition)


def technique_curves_run(recall_base: str) -> str:
    """The `run` of the techniques' PR curves in pr_curves (written by `vpr metrics`)."""
    return f"metrics-{recall_base}"


def write_result(lake: Lake, table: str, data: pl.DataFrame | pa.Table, *, wait: bool = True, **partition: str) -> None:
    """Replace partition `partition` (e.g. dataset="spedtest", run="...") of result table `table`.

    `data` carries every column of the table, partition columns included; the write is
    atomic like every lake write.
    """
    write_results(lake, [(table, data, partition)], wait=wait)


def write_results(lake: Lake, results: list[Result], *, wait: bool = True) -> None:
    """Replace several result partitions in one transaction: all of them or none."""
    for table, _, _ in results:
        if schema(table).kind != "result":
            raise VprError(f"table {table} is not a result table")
    with lake.transaction(wait=wait) as tx:
        for table, data, partition in results:
            tx.replace(table, **partition)
            checkpoint("results.write")
            tx.write(table, data, origin=table)
