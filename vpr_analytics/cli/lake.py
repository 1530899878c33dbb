"""`vpr lake check|repair|recover`: integrity of the lake, clean-up after dead writers, and
rebuilding a lost or damaged manifest."""

from __future__ import annotations

import sys

import click

from ..errors import VprError
from .common import Context, pass_ctx
from .options import option


@click.group("lake")
def lake_group() -> None:
    """Check the lake's integrity, repair it after a crash, or recover a damaged manifest."""


def _require_lake(ctx: Context) -> None:
    if not ctx.lake.exists():
        raise VprError(f"no lake at {ctx.lake_root}")


@lake_group.command("check")
@option("--no-hashes", is_flag=True, help="Skip re-hashing file contents (faster).")
@option("--outcomes", "recompute", is_flag=True,
              help="Also recompute outcomes from the stored scores (sql/outcomes/outcomes.sql) and compare.")
@pass_ctx
def check_command(ctx: Context, no_hashes: bool, recompute: bool) -> None:
    """Verify the manifest, every file against it (rows, hashes) and data_schema/, id ranges,
    and that no data file on disk is missing from it. Exit status 1 on any damage."""
    from ..lake_check import check_lake, check_manifest, check_outcomes

    _require_lake(ctx)
    problems = check_lake(ctx.lake, hashes=not no_hashes)
    if recompute and not problems:
        problems = check_outcomes(ctx.lake)
    manifest, _ = check_manifest(ctx.lake)
    for p in problems:
        click.echo(f"DAMAGED {p.file}: {p.problem}")
    if manifest is not None:
        leftovers = ctx.lake.leftovers()
        if leftovers:
            click.echo(f"{len(leftovers)} leftover item(s) of interrupted writers (ignored by readers; "
                       "`vpr lake repair` removes them)")
    if problems:
        listed = f" in {len(manifest.files)} file(s)" if manifest is not None else ""
        click.echo(f"{len(problems)} problem(s){listed}", err=True)
        sys.exit(1)
    assert manifest is not None
    click.echo(f"ok: {len(manifest.files)} file(s), manifest version {manifest.version}")


@lake_group.command("repair")
@pass_ctx
def repair_command(ctx: Context) -> None:
    """Remove leftovers of interrupted writers and files retired by earlier commits.

    Needs a valid manifest: it removes only what the manifest calls retired and the files
    of transactions that never committed (use `vpr lake recover` first if the manifest is
    damaged or lost)."""
    _require_lake(ctx)
    removed = ctx.lake.repair()
    click.echo(f"removed {len(removed)} leftover or retired item(s)")


@lake_group.command("recover")
@pass_ctx
def recover_command(ctx: Context) -> None:
    """Rebuild a lost or damaged manifest: from the newest intact committed copy
    (`_manifest.<version>.json`), plus data files on disk it does not list (partition path,
    schema, rows and hash checked). The damaged manifest is kept as a backup; files that
    cannot be restored are moved to `_quarantine/`, never deleted."""
    from ..lake_recover import recover

    _require_lake(ctx)
    report = recover(ctx.lake)
    if report.version is None:
        state = f"_manifest.json is intact ({report.kept} file(s))" if report.kept or (ctx.lake_root / "_manifest.json").exists() \
            else "the lake is empty"
        click.echo(f"nothing to recover: {state}")
    else:
        click.echo(f"recovered manifest version {report.version} from {report.base}: "
                   f"{report.kept} file(s) kept, {len(report.restored)} restored from disk")
        for rel in report.restored:
            click.echo(f"restored {rel}")
    for rel in report.missing:
        click.echo(f"LOST {rel}: listed by {report.base} but gone from disk (re-ingest or re-run its analysis)")
    for rel, why in report.quarantined:
        click.echo(f"NOT RESTORED {rel}: {why} (moved to {report.quarantine})")
    for rel in report.damaged:
        click.echo(f"DAMAGED {rel}: content differs from the manifest; recover cannot repair data "
                   "(re-ingest or re-run its analysis)")
    if report.backup is not None:
        click.echo(f"the damaged manifest is kept as {report.backup}")
    if report.damaged or report.missing:
        sys.exit(1)


def register(group: click.Group) -> None:
    group.add_command(lake_group)
