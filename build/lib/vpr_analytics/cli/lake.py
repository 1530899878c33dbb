"""`vpr lake check|repair`: integrity of the lake and clean-up after dead writers."""

from __future__ import annotations

import sys

import click

from ..errors import VprError
from ..lake_check import check_lake, check_outcomes
from .common import Context, pass_ctx


@click.group("lake")
def lake_group() -> None:
    """Check the lake's integrity or repair it after a crash."""


@lake_group.command("check")
@click.option("--no-hashes", is_flag=True, help="Skip re-hashing file contents (faster).")
@click.option("--outcomes", "recompute", is_flag=True,
              help="Also recompute outcomes from the stored scores (sql/outcomes/outcomes.sql) and compare.")
@pass_ctx
def check_command(ctx: Context, no_hashes: bool, recompute: bool) -> None:
    """Verify every file against the manifest (rows, hashes) and data_schema/, and id ranges."""
    if not ctx.lake.exists():
        raise VprError(f"no lake at {ctx.lake_root}")
    problems = check_lake(ctx.lake, hashes=not no_hashes)
    if recompute and not problems:
        problems = check_outcomes(ctx.lake)
    manifest = ctx.lake.manifest()
    for p in problems:
        click.echo(f"DAMAGED {p.file}: {p.problem}")
    leftovers = ctx.lake.leftovers()
    if leftovers:
        click.echo(f"{len(leftovers)} leftover file(s) of interrupted writers (ignored by readers; `vpr lake repair` removes them)")
    if problems:
        click.echo(f"{len(problems)} problem(s) in {len(manifest.files)} file(s)", err=True)
        sys.exit(1)
    click.echo(f"ok: {len(manifest.files)} file(s), manifest version {manifest.version}")


@lake_group.command("repair")
@pass_ctx
def repair_command(ctx: Context) -> None:
    """Remove leftovers of interrupted writers and files retired by earlier commits."""
    if not ctx.lake.exists():
        raise VprError(f"no lake at {ctx.lake_root}")
    removed = ctx.lake.repair()
    click.echo(f"removed {len(removed)} leftover or retired item(s)")


def register(group: click.Group) -> None:
    group.add_command(lake_group)
