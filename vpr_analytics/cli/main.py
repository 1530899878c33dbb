"""The `vpr` group: builds the context once; one error handler for every command."""

from __future__ import annotations

import importlib
import logging
import os
import sys
import traceback
from pathlib import Path

import click

from .. import __version__
from ..errors import VprError
from ..lake import default_root
from .common import Context

# each module defines `register(group)`; later issues add theirs here
COMMAND_MODULES = [
    "vpr_analytics.cli.ingest",
    "vpr_analytics.cli.query",
    "vpr_analytics.cli.metrics",
    "vpr_analytics.cli.lake",
    "vpr_analytics.cli.complementarity",
    "vpr_analytics.cli.significance",
    "vpr_analytics.cli.fusion",
    "vpr_analytics.cli.switchhit",
    "vpr_analytics.cli.images",
    "vpr_analytics.cli.report",
    "vpr_analytics.cli.voting",
]


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--lake", "lake", type=click.Path(path_type=Path), default=None,
              help="Lake folder (default: $VPR_LAKE or ./lake).")
@click.option("--debug", is_flag=True, help="Show tracebacks and the SQL of failing statements.")
@click.option("--no-wait", is_flag=True, help="Fail instead of waiting when another writer holds the lake.")
@click.option("--engine", "engine_name", type=click.Choice(["duckdb", "spark"]), default="duckdb", show_default=True,
              help="Query engine: DuckDB on this machine, or Apache Spark (the `spark` extra and Java 17).")
@click.option("--spark-master", default="local[2]", show_default=True,
              help="Spark master for --engine spark: local[N], spark://HOST:7077, yarn, k8s://...")
@click.option("--threads", type=click.IntRange(min=1), default=None, envvar="VPR_THREADS", show_envvar=True,
              help="DuckDB threads (default: DuckDB's choice, all cores). Results are identical for any count.")
@click.version_option(__version__, prog_name="vpr")
@click.pass_context
def cli(click_ctx: click.Context, lake: Path | None, debug: bool, no_wait: bool, engine_name: str,
        spark_master: str, threads: int | None) -> None:
    """Analytics for ensembles of Visual Place Recognition techniques."""
    if threads is not None:  # every engine of this process (pipeline steps included) uses it
        os.environ["VPR_THREADS"] = str(threads)
    if debug:
        logging.basicConfig(level=logging.DEBUG, format="%(name)s: %(message)s")
    click_ctx.obj = Context(lake_root=lake if lake is not None else default_root(), debug=debug, no_wait=no_wait,
                            engine_name=engine_name, spark_master=spark_master)
    click_ctx.call_on_close(lambda: click_ctx.obj._engine.close() if click_ctx.obj._engine else None)


for _module in COMMAND_MODULES:
    importlib.import_module(_module).register(cli)


def main(argv: list[str] | None = None) -> None:
    debug = "--debug" in (argv if argv is not None else sys.argv[1:])
    try:
        cli.main(args=argv, prog_name="vpr", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("Aborted.", err=True)
        sys.exit(1)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except VprError as exc:
        click.echo(click.style("Error: ", fg="red", bold=True) + str(exc), err=True)
        if debug:
            sql = getattr(exc, "sql", None)
            if sql:
                click.echo(sql, err=True)
            traceback.print_exc()
        sys.exit(1)
    except BrokenPipeError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(1)
    except Exception as exc:  # an unexpected failure is still one line unless --debug
        if debug:
            traceback.print_exc()
        click.echo(click.style("Error: ", fg="red", bold=True) + f"internal error: {type(exc).__name__}: {exc} "
                   "(rerun with --debug for the traceback)", err=True)
        sys.exit(1)
