"""`vpr complementarity` (docs/methods.md §2 pair table), `vpr complementarity bounds` and `vpr oracle`.

Each takes several datasets (-d a -d b): `complementarity` and `oracle` list each dataset's
rows (the `dataset` column says whose); `bounds` summarises C_BA over them.
"""

from __future__ import annotations

import click

from ..analytics import complementarity, oracle
from ..errors import VprError
from ..runs.pairs import run_bounds, run_complementarity, run_oracle
from ..settings import OracleSettings
from .common import (
    Context,
    emit,
    format_option,
    note,
    pass_ctx,
    per_dataset,
    require_datasets,
    require_techniques,
    with_dataset,
)
from .options import dataset_option, option, save_option, settings_options, technique_option


def _names(values: tuple[str, ...]) -> list[str]:
    return [p.strip() for v in values for p in v.split(",") if p.strip()]


@click.group("complementarity", invoke_without_command=True)
@dataset_option(multiple=True, required=False, help="Dataset id (as listed by `vpr datasets`); repeat for several.")
@option("--primary", "-p", "primaries", multiple=True, help="Only pairs with this primary (repeatable).")
@technique_option()
@format_option
@save_option()
@click.pass_context
def complementarity_group(click_ctx: click.Context, datasets: tuple[str, ...], primaries: tuple[str, ...],
                          techniques: tuple[str, ...], fmt: str, save: bool) -> None:
    """Every ordered pair (primary A, secondary B): 2x2 counts, C_BA = T/(T+F), MAPE, Jaccard overlap.

    Example: vpr complementarity --dataset spedtest --primary netvlad
    """
    if click_ctx.invoked_subcommand is not None:
        if datasets:
            raise VprError(f"give --dataset after `{click_ctx.invoked_subcommand}` "
                           f"(vpr complementarity {click_ctx.invoked_subcommand} --dataset D ...)")
        return
    ctx = click_ctx.find_object(Context)
    assert ctx is not None
    if not datasets:
        raise VprError("vpr complementarity needs --dataset D (or the subcommand `bounds --dataset D1 --dataset D2`)")
    frames = []
    for ds in require_datasets(ctx, datasets):
        chosen = require_techniques(ctx, ds, techniques) if techniques else None
        primary = require_techniques(ctx, ds, primaries) if primaries else None
        if primary and chosen is not None:
            chosen += [p for p in primary if p not in chosen]
        table = run_complementarity(ctx.engine, ctx.lake, ds, chosen, save=save, wait=not ctx.no_wait)
        if primary:
            table = table.filter(table["primary"].is_in(primary))
        frames.append((ds, table.select(complementarity.CLI_COLUMNS)))
    emit(with_dataset(frames), fmt, title=f"complementarity on {', '.join(ds for ds, _ in frames)}")


@complementarity_group.command("bounds")
@dataset_option(multiple=True, help="A dataset of the set K (repeat).")
@technique_option()
@format_option
@save_option("Also write the bounds to the lake (complementarity_bounds, under each dataset of the set).")
@pass_ctx
def bounds_command(ctx: Context, datasets: tuple[str, ...], techniques: tuple[str, ...], fmt: str,
                   save: bool) -> None:
    """Lower (min), median and upper (max) C_BA per ordered pair over the datasets given.

    Example: vpr complementarity bounds --dataset spedtest --dataset corridor
    """
    dss = require_datasets(ctx, datasets)
    result = run_bounds(ctx.engine, ctx.lake, dss, _names(techniques) or None, save=save, wait=not ctx.no_wait)
    for technique, absent in result.missing.items():
        note(f"technique {technique} is missing from dataset(s) {', '.join(absent)}: "
             f"its pairs use only the datasets that have it (see n_datasets)")
    for row in result.undefined.iter_rows(named=True):
        note(f"C({row['secondary']}, {row['primary']}) is undefined (NaN: {row['primary']} never wrong) on "
             f"{', '.join(row['datasets'])}; left out of that pair's bounds")
    emit(result.table.select(complementarity.BOUNDS_COLUMNS), fmt, title=f"C_BA bounds over {', '.join(dss)}")


@click.command("oracle")
@dataset_option(multiple=True)
@option("--size", "-k", "size", type=int, required=True, help="Number of techniques per subset (K).")
@settings_options(OracleSettings)
@technique_option()
@format_option
@save_option()
@pass_ctx
def oracle_command(ctx: Context, datasets: tuple[str, ...], size: int, settings: OracleSettings,
                   techniques: tuple[str, ...], fmt: str, save: bool) -> None:
    """Best subsets of K techniques by oracle accuracy (a query counts if any member is right).

    Example: vpr oracle --dataset corridor --size 3 --top 5
    """
    frames = []
    for ds in require_datasets(ctx, datasets):
        chosen = require_techniques(ctx, ds, techniques)
        run = run_oracle(ctx.engine, ctx.lake, ds, size, chosen, settings, save=save, wait=not ctx.no_wait)
        if run.greedy_note:
            note(f"{ds}: {run.greedy_note}" if len(datasets) > 1 else run.greedy_note)
        frames.append((ds, run.table.select(oracle.COLUMNS)))
    shown = per_dataset(frames)
    emit(shown, fmt, title=f"oracle subsets of size {size} on {', '.join(ds for ds, _ in frames)}")


def register(group: click.Group) -> None:
    group.add_command(complementarity_group)
    group.add_command(oracle_command)
