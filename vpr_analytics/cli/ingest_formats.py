"""`vpr ingest tutorial` and `vpr ingest vme`: today's techniques' outputs in one command each."""

from __future__ import annotations

from pathlib import Path

import click

from ..settings import TutorialSettings, VmeSettings
from .common import Context, max_ratio_option, pass_ctx
from .gt_options import PathArg, layout_types
from .ingest import replace_option, report, top_k_option
from .options import option, settings_options


@click.command("tutorial")
@click.argument("path", type=PathArg)
@option("--dataset", "-d", required=True, help="Dataset id (stored as its slug).")
@option("--technique", "-t", default=None,
              help="Technique id of a plain S file (files S_<technique>.* are named by their files).")
@settings_options(TutorialSettings, into=None, types=layout_types(TutorialSettings))
@option("--key", default=None, help="Array or variable holding S (default: S in a file that also holds "
                                          "the GT, else the single one).")
@option("--distance", is_flag=True, help="S holds distances (smaller = more similar): negate them.")
@top_k_option
@replace_option
@max_ratio_option
@pass_ctx
def tutorial_command(ctx: Context, path: Path, dataset: str, technique: str | None, layout: str, gt_layout: str,
                     soft: str, key: str | None, distance: bool, frame_aligned: bool, top_k: int | None,
                     replace_names: bool, max_ratio: float) -> None:
    """Ingest a VPR_Tutorial output: PATH is an .npz/.mat holding S, GThard (and GTsoft), or a folder
    holding such a GT file (GT.npz, gt.mat with struct GT, ...) and S.* or S_<technique>.* score files."""
    from ..ingest.top_k import check_top_k
    from ..ingest.tutorial import ingest_tutorial

    check_top_k(top_k)
    report(ingest_tutorial(ctx.lake, path, dataset, technique, layout=layout, gt_layout=gt_layout, soft=soft,
                           key=key, distance=distance, frame_aligned=frame_aligned, top_k=top_k,
                           wait=not ctx.no_wait, replace_names=replace_names, max_ratio=max_ratio))


@click.command("vme")
@click.argument("folder", type=PathArg)
@option("--dataset", "-d", required=True, help="Dataset id (stored as its slug).")
@option("--technique", "-t", default=None, help="Technique id (default: the run's method, from info.log).")
@option("--queries-list", type=PathArg, default=None,
              help="Query image names in descriptor order, one per line (e.g. queries_images_paths.txt).")
@option("--database-list", type=PathArg, default=None, help="Database image names, as --queries-list.")
@option("--queries-folder", type=PathArg, default=None,
              help="Query image folder, read for names only (its *_images_paths.txt, else **/*.jpg sorted).")
@option("--database-folder", type=PathArg, default=None, help="Database image folder, as --queries-folder.")
@settings_options(VmeSettings, into=None)
@top_k_option
@replace_option
@max_ratio_option
@pass_ctx
def vme_command(ctx: Context, folder: Path, dataset: str, technique: str | None, queries_list: Path | None,
                database_list: Path | None, queries_folder: Path | None, database_folder: Path | None,
                radius: float | None, top_k: int | None, replace_names: bool, max_ratio: float) -> None:
    """Ingest a VPR-methods-evaluation run folder: queries_descriptors.npy, database_descriptors.npy and the
    image names (UTM in @east@north@ file names); similarity = minus L2, GT by radius."""
    from ..ingest.top_k import check_top_k
    from ..ingest.vme import ingest_vme

    check_top_k(top_k)
    report(ingest_vme(ctx.lake, folder, dataset, technique, queries_list=queries_list, database_list=database_list,
                      queries_folder=queries_folder, database_folder=database_folder, radius=radius, top_k=top_k,
                      wait=not ctx.no_wait, replace_names=replace_names, max_ratio=max_ratio))


def register(group: click.Group) -> None:
    from .ingest import ingest_group

    ingest_group.add_command(tutorial_command)
    ingest_group.add_command(vme_command)
