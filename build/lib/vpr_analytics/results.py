"""Writing analysis results to the lake's result tables (declared in data_schema/ with kind = "result")."""

from __future__ import annotations

import polars as pl
import pyarrow as pa

from .errors import VprError
from .lake import Lake
from .schema import schema


def write_result(lake: Lake, table: str, data: pl.DataFrame | pa.Table, *, wait: bool = True, **partition: str) -> None:
    """Replace partition `partition` (e.g. dataset="spedtest", run="...") of result table `table`.

    `data` carries every column of the table, partition columns included; the write is
    atomic like every lake write.
    """
    spec = schema(table)
    if spec.kind != "result":
        raise VprError(f"table {table} is not a result table")
    with lake.transaction(wait=wait) as tx:
        tx.replace(table, **partition)
        tx.write(table, data, origin=table)
