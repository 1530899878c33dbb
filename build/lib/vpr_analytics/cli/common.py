"""What every command shares: the context (lake, engine), output formats, common options."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import click
import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..lake import Lake
from ..slug import slugify


@dataclass
class Context:
    lake_root: Path
    debug: bool = False
    no_wait: bool = False
    engine_name: str = "duckdb"  # --engine: "duckdb" or "spark"
    spark_master: str = "local[2]"  # --spark-master
    _engine: Engine | None = field(default=None, repr=False)

    @property
    def lake(self) -> Lake:
        return Lake(self.lake_root)

    @property
    def engine(self) -> Engine:
        """The one engine of this invocation, over the lake (opened on first use): DuckDB, or
        with --engine spark a SparkEngine, which has Engine's API."""
        if self._engine is None:
            if not self.lake_root.is_dir():
                raise VprError(f"no lake at {self.lake_root} (ingest a dataset first, or pass --lake PATH)")
            if self.engine_name == "spark":
                from ..engine_spark import SparkEngine, unavailable_reason

                reason = unavailable_reason()
                if reason:
                    raise VprError(f"--engine spark: {reason}")
                spark = SparkEngine(self.lake_root, master=self.spark_master, log_level="WARN" if self.debug else "FATAL")
                self._engine = cast(Engine, spark)
            else:
                self._engine = Engine(self.lake_root)
        return self._engine


pass_ctx = click.make_pass_decorator(Context)

format_option = click.option(
    "--format", "fmt", type=click.Choice(["table", "csv", "json"]), default="table", show_default=True,
    help="Output format.",
)


def dataset_option(**kw: Any) -> Any:
    return click.option("--dataset", "-d", required=True, help="Dataset id (as listed by `vpr datasets`).", **kw)


def require_dataset(ctx: Context, name: str) -> str:
    """The slug of `name`, after checking the lake holds that dataset."""
    ds = slugify(name, "dataset")
    known = ctx.lake.partition_values("datasets", "dataset")
    if ds not in known:
        raise VprError(f"unknown dataset {name!r} in lake {ctx.lake_root}; it holds: {', '.join(known) or 'nothing'}")
    return ds


def require_techniques(ctx: Context, dataset: str, names: list[str] | tuple[str, ...] | None) -> list[str]:
    """Technique slugs (all of the dataset's when `names` is empty), each checked to exist."""
    known = ctx.lake.partition_values("techniques", "technique", dataset=dataset)
    if not names:
        return known
    out = []
    for name in names:
        for part in str(name).split(","):
            if not part.strip():
                continue
            t = slugify(part.strip(), "technique")
            if t not in known:
                raise VprError(f"unknown technique {part.strip()!r} in dataset {dataset}; it has: {', '.join(known)}")
            if t not in out:
                out.append(t)
    return out


def _json_value(v: Any) -> Any:
    if isinstance(v, float) and (math.isnan(v) or math.isinf(v)):
        return None if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return v


def emit(frame: pl.DataFrame, fmt: str, *, title: str | None = None) -> None:
    """Print a result table as an aligned table, CSV or JSON (a list of row objects)."""
    if fmt == "csv":
        sys.stdout.write(_csv_frame(frame).write_csv(float_precision=None))
    elif fmt == "json":
        rows = [{k: _json_value(v) for k, v in row.items()} for row in frame.to_dicts()]
        sys.stdout.write(json.dumps(rows, indent=2, default=str) + "\n")
    else:
        if title:
            click.echo(click.style(title, bold=True))
        with pl.Config(tbl_rows=-1, tbl_cols=-1, tbl_width_chars=200, fmt_str_lengths=80,
                       tbl_hide_dataframe_shape=True, tbl_hide_column_data_types=True, float_precision=4):
            click.echo(str(_csv_frame(frame)))


def _csv_frame(frame: pl.DataFrame) -> pl.DataFrame:
    """Lists become ';'-joined strings, so CSV and table output can show them."""
    casts = [
        pl.col(c).cast(pl.List(pl.String)).list.join(";").alias(c)
        for c, t in frame.schema.items() if isinstance(t, pl.List)
    ]
    return frame.with_columns(casts) if casts else frame


def note(message: str) -> None:
    """A remark for the user on stderr, so stdout stays machine-readable."""
    click.echo(click.style("note: ", fg="yellow") + message, err=True)
