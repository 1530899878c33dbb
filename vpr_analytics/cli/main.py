"""The `vpr` group: builds the context once; one error handler for every command.

Commands load lazily: `vpr --version`, `vpr --help` and light commands such as `vpr sql`
import only what they use (no altair, scipy, OpenCV ...). Each command module defines
`register(group)`; LAZY_COMMANDS names, for every command, the modules that register it and
its one-line help (what `vpr --help` shows without importing anything;
tests/test_cli_imports.py checks it matches the command's own help).
"""

from __future__ import annotations

import importlib
import logging
import os
import sys
import traceback
from dataclasses import dataclass
from pathlib import Path

import click

from .. import __version__
from ..errors import VprError, one_line
from .options import VprOption, option

_M = "vpr_analytics.cli."


@dataclass(frozen=True)
class LazyCommand:
    modules: tuple[str, ...]  # imported, each `register`ed, in this order, when the command is needed
    short_help: str


# a new command: one line here (its module's `register` adds it)
LAZY_COMMANDS: dict[str, LazyCommand] = {
    "ingest": LazyCommand((_M + "ingest", _M + "images", _M + "ingest_formats"),
                          "Turn precomputed results, descriptors, images or the embedded sample into lake tables."),
    "fetch": LazyCommand((_M + "images",), "Download a registered dataset (resumable, checksum-verified) and unpack it safely."),
    "registry": LazyCommand((_M + "images",), "List the datasets `vpr ingest images` and `vpr fetch` know."),
    "sql": LazyCommand((_M + "query",), "Run read-only SQL against views named after the lake's tables (scores, outcomes, ...)."),
    "datasets": LazyCommand((_M + "query",), "List the datasets in the lake with their names, sizes, GT protocol and techniques."),
    "metrics": LazyCommand((_M + "metrics",),
                           "Accuracy, R@5/10/20, AUC-PR, PR0, RP100, EP, F1max and mAP, one row per technique."),
    "pr-curve": LazyCommand((_M + "metrics",),
                            "The PR curve's points (threshold ascending, the final point recall 0, precision 1 last)."),
    "lake": LazyCommand((_M + "lake",), "Check the lake's integrity, repair it after a crash, or recover a damaged manifest."),
    "complementarity": LazyCommand((_M + "complementarity",), "Every ordered pair (primary A, secondary B): 2x2 counts, "
                                   "C_BA = T/(T+F), MAPE, Jaccard overlap."),
    "oracle": LazyCommand((_M + "complementarity",),
                          "Best subsets of K techniques by oracle accuracy (a query counts if any member is right)."),
    "mcnemar": LazyCommand((_M + "significance",),
                           "Every pair of techniques once (first = the better): N_sf, N_fs, Z, exact p, Holm's p_holm."),
    "leaderboard": LazyCommand((_M + "leaderboard",), "Every system of the dataset (each technique, each stored run of "
                               "SwitchHit, SwitchFuse, calibrated selection, fusion and voting), sorted by accuracy, cost and name, against "
                               "the best single technique."),
    "recommend": LazyCommand((_M + "recommend",), "Which system to deploy: the best candidate ensemble under a cost "
                             "budget, its accuracy estimated by nested cross-validation against the best single "
                             "technique."),
    "fuse": LazyCommand((_M + "fusion",),
                        "Fuse a fixed set of techniques for every query: normalise, sum, argmax (docs/methods.md §5)."),
    "switchfuse": LazyCommand((_M + "fusion",), "SwitchFuse: each unit picks a technique per query by SwitchHit; the "
                              "picks are fused (docs/methods.md §5)."),
    "evidence": LazyCommand((_M + "switchhit",), "Per-bin evidence of one technique (docs/methods.md §3): counts, prior, "
                            "likelihoods, posterior, Bayes factor."),
    "switchhit": LazyCommand((_M + "switchhit",), "SwitchHit (docs/methods.md §4): primary first, switch while the "
                             "posterior is <= theta."),
    "confidence": LazyCommand((_M + "confidence",), "How well top1, margin, ratio and zscore predict a correct match "
                              "(docs/methods.md §12): AUC-PR, AUROC, ECE, Brier."),
    "select": LazyCommand((_M + "confidence",), "Calibrated selection (docs/methods.md §12): per query, the technique "
                          "whose calibrated p is highest, or a cascade."),
    "vote": LazyCommand((_M + "voting",), "Elect a reference per query by voting among techniques; print accuracy, "
                        "AUC-PR, EP per scheme."),
    "seqmatch": LazyCommand((_M + "sequence",), "Store sequence techniques <T>_seq<L>: each score averaged along "
                            "the diagonal over L frames (docs/methods.md §13)."),
    "report": LazyCommand((_M + "report",), "Write one self-contained HTML report (opens offline) of what the lake "
                          "holds for the datasets."),
    "chart": LazyCommand((_M + "report",), "Export one chart of the report: vpr chart NAME --dataset D --out "
                         "FILE.(html|svg|png)."),
    "pipeline": LazyCommand((_M + "report",), "Ingest (the embedded sample, a VPR-Bench tree or images), run every "
                            "analysis and write the report of one dataset."),
}


def load_commands(modules: tuple[str, ...]) -> click.Group:
    """A scratch group holding every command the `modules` register."""
    scratch = click.Group()
    for module in modules:
        importlib.import_module(module).register(scratch)
    return scratch


class LazyGroup(click.Group):
    """A click group that imports a command's modules only when the command is looked up."""

    def __init__(self, *args, lazy: dict[str, LazyCommand], **kwargs):  # type: ignore[no-untyped-def]
        super().__init__(*args, **kwargs)
        self.lazy = lazy

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*self.commands, *self.lazy})

    def get_command(self, ctx: click.Context | None, cmd_name: str) -> click.Command | None:  # type: ignore[override]
        if cmd_name in self.commands or cmd_name not in self.lazy:
            return self.commands.get(cmd_name)
        loaded = load_commands(self.lazy[cmd_name].modules)
        if cmd_name not in loaded.commands:
            raise VprError(f"internal: {', '.join(self.lazy[cmd_name].modules)} register no command {cmd_name!r}")
        self.add_command(loaded.commands[cmd_name], cmd_name)
        return self.commands[cmd_name]

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """Every command with its one-line help, importing none that is not loaded yet."""
        names = self.list_commands(ctx)
        if not names:
            return
        limit = formatter.width - 6 - max(len(n) for n in names)
        rows = []
        for name in names:
            cmd = self.commands.get(name) or click.Command(name, help=self.lazy[name].short_help)
            if not cmd.hidden:
                rows.append((name, cmd.get_short_help_str(limit)))
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, lazy=LAZY_COMMANDS, context_settings={"help_option_names": ["-h", "--help"]})
@option("--lake", "lake", type=click.Path(path_type=Path), default=None,
              help="Lake folder (default: $VPR_LAKE or ./lake).")
@option("--debug", is_flag=True, help="Show tracebacks and the SQL of failing statements; run each SQL "
        "pipeline step by step, logging every step's rows, columns and SQL.")
@option("--no-wait", is_flag=True, help="Fail instead of waiting when another writer holds the lake.")
@option("--engine", "engine_name", type=click.Choice(["duckdb", "spark"]), default="duckdb", show_default=True,
              help="Query engine: DuckDB on this machine, or Apache Spark (the `spark` extra and Java 17).")
@option("--spark-master", default="local[2]", show_default=True,
              help="Spark master for --engine spark: local[N], spark://HOST:7077, yarn, k8s://...")
@option("--threads", type=click.IntRange(min=1), default=None, envvar="VPR_THREADS", show_envvar=True,
              help="DuckDB threads (default: DuckDB's choice, all cores). Results are identical for any count.")
@click.version_option(__version__, prog_name="vpr", cls=VprOption)
@click.pass_context
def cli(click_ctx: click.Context, lake: Path | None, debug: bool, no_wait: bool, engine_name: str,
        spark_master: str, threads: int | None) -> None:
    """Analytics for ensembles of Visual Place Recognition techniques."""
    from ..lake import default_root
    from .common import Context

    if threads is not None:  # every engine of this process (pipeline steps included) uses it
        os.environ["VPR_THREADS"] = str(threads)
    if debug:  # tracebacks, and (Context.engine) every pipeline step materialised and logged
        logging.basicConfig(level=logging.DEBUG, format="%(name)s: %(message)s")
    click_ctx.obj = Context(lake_root=lake if lake is not None else default_root(), debug=debug, no_wait=no_wait,
                            engine_name=engine_name, spark_master=spark_master)
    click_ctx.call_on_close(lambda: click_ctx.obj._engine.close() if click_ctx.obj._engine else None)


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
        click.echo(click.style("Error: ", fg="red", bold=True) + one_line(str(exc)), err=True)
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
        message = f"internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)"
        click.echo(click.style("Error: ", fg="red", bold=True) + one_line(message), err=True)
        sys.exit(1)
