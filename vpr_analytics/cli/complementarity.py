"""`vpr complementarity` (docs/methods.md §2 pair table), `vpr complementarity bounds` and `vpr oracle`."""

from __future__ import annotations

import click
import polars as pl

from ..analytics import complementarity, oracle
from ..errors import VprError
from ..results import write_result
from .common import Context, emit, format_option, note, pass_ctx, require_dataset, require_techniques

technique_option = click.option(
    "--technique", "-t", "techniques", multiple=True,
    help="Only these techniques (repeat or comma-separate; default: all of the dataset).",
)
save_option = click.option("--save/--no-save", default=True, show_default=True,
                           help="Also write the result table to the lake.")


def _names(values: tuple[str, ...]) -> list[str]:
    return [p.strip() for v in values for p in v.split(",") if p.strip()]


@click.group("complementarity", invoke_without_command=True)
@click.option("--dataset", "-d", help="Dataset id (as listed by `vpr datasets`).")
@click.option("--primary", "-p", "primaries", multiple=True, help="Only pairs with this primary (repeatable).")
@technique_option
@format_option
@save_option
@click.pass_context
def complementarity_group(click_ctx: click.Context, dataset: str | None, primaries: tuple[str, ...],
                          techniques: tuple[str, ...], fmt: str, save: bool) -> None:
    """Every ordered pair (primary A, secondary B): 2x2 counts, C_BA = T/(T+F), MAPE, Jaccard overlap.

    Example: vpr complementarity --dataset spedtest --primary netvlad
    """
    if click_ctx.invoked_subcommand is not None:
        return
    ctx = click_ctx.find_object(Context)
    assert ctx is not None
    if dataset is None:
        raise VprError("vpr complementarity needs --dataset D (or the subcommand `bounds --dataset D1 --dataset D2`)")
    ds = require_dataset(ctx, dataset)
    chosen = require_techniques(ctx, ds, techniques) if techniques else None
    primary = require_techniques(ctx, ds, primaries) if primaries else None
    if primary and chosen is not None:
        chosen += [p for p in primary if p not in chosen]
    table = complementarity.pair_table(ctx.engine, ds, chosen)
    if save:
        full = table if chosen is None else complementarity.pair_table(ctx.engine, ds)
        write_result(ctx.lake, "complementarity_pairs", full, wait=not ctx.no_wait, dataset=ds)
    if primary:
        table = table.filter(table["primary"].is_in(primary))
    emit(table.select(complementarity.CLI_COLUMNS), fmt, title=f"complementarity on {ds}")


@complementarity_group.command("bounds")
@click.option("--dataset", "-d", "datasets", multiple=True, required=True, help="A dataset of the set K (repeat).")
@technique_option
@format_option
@pass_ctx
def bounds_command(ctx: Context, datasets: tuple[str, ...], techniques: tuple[str, ...], fmt: str) -> None:
    """Lower (min), median and upper (max) C_BA per ordered pair over the datasets given.

    Example: vpr complementarity bounds --dataset spedtest --dataset corridor
    """
    dss = list(dict.fromkeys(require_dataset(ctx, d) for d in _names(datasets)))
    result = complementarity.bounds(ctx.engine, dss, _names(techniques) or None)
    for technique, absent in result.missing.items():
        note(f"technique {technique} is missing from dataset(s) {', '.join(absent)}: "
             f"its pairs use only the datasets that have it (see n_datasets)")
    for row in result.undefined.iter_rows(named=True):
        note(f"C({row['secondary']}, {row['primary']}) is undefined (NaN: {row['primary']} never wrong) on "
             f"{', '.join(row['datasets'])}; left out of that pair's bounds")
    emit(result.table.select(complementarity.BOUNDS_COLUMNS), fmt, title=f"C_BA bounds over {', '.join(dss)}")


@click.command("oracle")
@click.option("--dataset", "-d", required=True, help="Dataset id (as listed by `vpr datasets`).")
@click.option("--size", "-k", "size", type=int, required=True, help="Number of techniques per subset (K).")
@click.option("--top", "-n", "top", type=int, default=5, show_default=True, help="How many best subsets to list.")
@click.option("--method", type=click.Choice(oracle.METHODS), default="auto", show_default=True,
              help=f"auto: exhaustive when C(n, K) <= {oracle.MAX_EXHAUSTIVE}, else greedy.")
@technique_option
@format_option
@save_option
@pass_ctx
def oracle_command(ctx: Context, dataset: str, size: int, top: int, method: str, techniques: tuple[str, ...],
                   fmt: str, save: bool) -> None:
    """Best subsets of K techniques by oracle accuracy (a query counts if any member is right).

    Example: vpr oracle --dataset corridor --size 3 --top 5
    """
    ds = require_dataset(ctx, dataset)
    chosen = require_techniques(ctx, ds, techniques)
    table = oracle.oracle_subsets(ctx.engine, ds, size, top=top, techniques=chosen, method=method)
    if method == "auto" and table["method"][0] == "greedy":
        note(f"C({len(chosen)}, {size}) subsets is more than {oracle.MAX_EXHAUSTIVE}: greedy selection, may miss the best")
    if save:
        stored = table.with_columns(pl.lit(ds).alias("dataset"), pl.lit(chosen, dtype=pl.List(pl.String)).alias("candidates"))
        write_result(ctx.lake, "oracle_subsets", stored, wait=not ctx.no_wait, dataset=ds, size=str(size))
    emit(table.select(oracle.COLUMNS), fmt, title=f"oracle subsets of size {size} on {ds}")


def register(group: click.Group) -> None:
    group.add_command(complementarity_group)
    group.add_command(oracle_command)
