"""What every command shares: the context (lake, engine), output formats, common options."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import click
import polars as pl

from ..engine import Engine
from ..errors import VprError
from ..lake import Lake
from ..limits import MAX_RATIO
from ..slug import slugify
from .options import option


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
        with --engine spark a SparkEngine; both implement the Engine interface."""
        if self._engine is None:
            if not self.lake_root.is_dir():
                raise VprError(f"no lake at {self.lake_root} (ingest a dataset first, or pass --lake PATH)")
            if self.engine_name == "spark":
                from ..engine_spark import SparkEngine, unavailable_reason

                reason = unavailable_reason()
                if reason:
                    raise VprError(f"--engine spark: {reason}")
                self._engine = SparkEngine(self.lake_root, master=self.spark_master,
                                           log_level="WARN" if self.debug else "FATAL")
            else:
                self._engine = Engine(self.lake_root)
            self._engine.debug = self.debug  # --debug: pipelines run step by step (sqlpipeline)
        return self._engine


pass_ctx = click.make_pass_decorator(Context)

max_ratio_option = option(
    "--max-ratio", "max_ratio", type=click.FloatRange(min=1), default=MAX_RATIO, show_default=True,
    help="Refuse a compressed member (.npz, .mat, zip, tar.gz) that inflates to more than this many times its size.")

_WIDE, _COLUMNS = "vpr_wide", "vpr_columns"


def _remember(param_key: str) -> Any:
    def store(click_ctx: click.Context, _param: click.Parameter, value: Any) -> Any:
        click_ctx.meta[param_key] = value
        return value
    return store


def format_option(f: Any) -> Any:
    """--format table|csv|json, plus --wide and --columns for the table (read by `emit`)."""
    f = option("--columns", "columns", default=None, expose_value=False, callback=_remember(_COLUMNS),
               help="Comma-separated columns to print (any format), in that order.")(f)
    f = option("--wide", is_flag=True, expose_value=False, callback=_remember(_WIDE),
               help="Table format: every column, however wide.")(f)
    return option("--format", "fmt", type=click.Choice(["table", "csv", "json"]), default="table",
                  show_default=True, help="Output format.")(f)


def require_datasets(ctx: Context, names: tuple[str, ...] | list[str]) -> list[str]:
    """The slugs of `names` (each may be comma-separated), each checked, duplicates dropped. A
    name the lake holds whole is taken whole, comma or not (names are slugged at ingest)."""
    known = ctx.lake.partition_values("datasets", "dataset")

    def parts(n: str) -> list[str]:
        if slugify(n, "dataset") in known:
            return [n]
        return [q.strip() for q in n.split(",") if q.strip()] or [n]

    wanted = [p for n in names for p in parts(str(n))]
    return list(dict.fromkeys(require_dataset(ctx, n) for n in wanted))  # an empty name: require_dataset says why


def with_dataset(frames: list[tuple[str, pl.DataFrame]]) -> pl.DataFrame:
    """One frame of several datasets' rows: a `dataset` column first (unless the frames have one)."""
    out = [f if "dataset" in f.columns else f.select(pl.lit(ds).alias("dataset"), pl.all()) for ds, f in frames]
    return pl.concat(out, how="vertical_relaxed")


def per_dataset(frames: list[tuple[str, pl.DataFrame]]) -> pl.DataFrame:
    """What a command given one or several -d prints: one dataset's rows as ever, several
    datasets' rows with a `dataset` column first."""
    return frames[0][1] if len(frames) == 1 else with_dataset(frames)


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


def _chosen_columns(frame: pl.DataFrame) -> list[str] | None:
    """The --columns of this command, checked against the frame, or None."""
    click_ctx = click.get_current_context(silent=True)
    text = click_ctx.meta.get(_COLUMNS) if click_ctx is not None else None
    if not text:
        return None
    names = [c.strip() for c in str(text).split(",") if c.strip()]
    unknown = [c for c in names if c not in frame.columns]
    if unknown:
        raise VprError(f"--columns: no column {unknown[0]!r}; the table has: {', '.join(frame.columns)}")
    return list(dict.fromkeys(names))


def emit(frame: pl.DataFrame, fmt: str, *, title: str | None = None, columns: list[str] | None = None) -> None:
    """Print a result table as an aligned table, CSV or JSON (a list of row objects).

    CSV and JSON carry every column at full precision. The table shows `columns` (the
    command's default selection; all when None), floats to 4 significant digits, fitted to
    the terminal width; `--wide` shows every column, `--columns a,b` those (in any format).
    """
    chosen = _chosen_columns(frame)
    if chosen is not None:
        frame = frame.select(chosen)
    if fmt == "csv":
        sys.stdout.write(_csv_frame(frame).write_csv(float_precision=None))
    elif fmt == "json":
        rows = [{k: _json_value(v) for k, v in row.items()} for row in frame.to_dicts()]
        sys.stdout.write(json.dumps(rows, indent=2, default=str) + "\n")
    else:
        from .tables import render

        click_ctx = click.get_current_context(silent=True)
        wide = bool(click_ctx.meta.get(_WIDE)) if click_ctx is not None else False
        fit = chosen is None and not wide
        left_out: list[str] = []
        if fit and columns is not None:
            left_out = [c for c in frame.columns if c not in columns]
            frame = frame.select([c for c in columns if c in frame.columns])
        if title:
            click.echo(click.style(title, bold=True))
        out = render(frame, fit=fit)
        click.echo(out.text)
        left_out = out.hidden + left_out
        if left_out:
            note(f"not shown: {', '.join(left_out)} (--wide: every column; --columns a,b: those)")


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
