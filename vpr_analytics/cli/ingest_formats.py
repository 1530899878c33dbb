"""`vpr ingest tutorial` and `vpr ingest vme`: today's techniques' outputs in one command each."""

from __future__ import annotations

from pathlib import Path

import click

from .common import Context, max_ratio_option, pass_ctx
from .gt_options import LayoutType, PathArg, layout_option
from .ingest import replace_option, report, top_k_option


@click.command("tutorial")
@click.argument("path", type=PathArg)
@click.option("--dataset", "-d", required=True, help="Dataset id (stored as its slug).")
@click.option("--technique", "-t", default=None,
              help="Technique id of a plain S file (files S_<technique>.* are named by their files).")
@layout_option("rq")
@click.option("--gt-layout", type=LayoutType("--gt-layout"), default="rq", show_default=True,
              help="Orientation of GThard / GTsoft (VPR_Tutorial writes them refs x queries).")
@click.option("--gt-soft", type=click.Choice(["ignore", "mask"]), default="ignore", show_default=True,
              help="mask: pairs in GTsoft but not GThard are 'don't care' (similarity set to the matrix minimum).")
@click.option("--key", default=None, help="Array or variable holding S (default: S in a file that also holds "
                                          "the GT, else the single one).")
@click.option("--distance", is_flag=True, help="S holds distances (smaller = more similar): negate them.")
@click.option("--frame-aligned", is_flag=True,
              help="Query i and reference i show the same place: allows tolerance sweeps.")
@top_k_option
@replace_option
@max_ratio_option
@pass_ctx
def tutorial_command(ctx: Context, path: Path, dataset: str, technique: str | None, layout: str, gt_layout: str,
                     gt_soft: str, key: str | None, distance: bool, frame_aligned: bool, top_k: int | None,
                     replace_names: bool, max_ratio: float) -> None:
    """Ingest a VPR_Tutorial output: PATH is an .npz/.mat holding S, GThard (and GTsoft), or a folder
    holding such a GT file (GT.npz, gt.mat with struct GT, ...) and S.* or S_<technique>.* score files."""
    from ..ingest.top_k import check_top_k
    from ..ingest.tutorial import ingest_tutorial

    check_top_k(top_k)
    report(ingest_tutorial(ctx.lake, path, dataset, technique, layout=layout, gt_layout=gt_layout, soft=gt_soft,
                           key=key, distance=distance, frame_aligned=frame_aligned, top_k=top_k,
                           wait=not ctx.no_wait, replace_names=replace_names, max_ratio=max_ratio))


@click.command("vme")
@click.argument("folder", type=PathArg)
@click.option("--dataset", "-d", required=True, help="Dataset id (stored as its slug).")
@click.option("--technique", "-t", default=None, help="Technique id (default: the run's method, from info.log).")
@click.option("--queries-list", type=PathArg, default=None,
              help="Query image names in descriptor order, one per line (e.g. queries_images_paths.txt).")
@click.option("--database-list", type=PathArg, default=None, help="Database image names, as --queries-list.")
@click.option("--queries-folder", type=PathArg, default=None,
              help="Query image folder, read for names only (its *_images_paths.txt, else **/*.jpg sorted).")
@click.option("--database-folder", type=PathArg, default=None, help="Database image folder, as --queries-folder.")
@click.option("--radius", type=click.FloatRange(min=0), default=None, metavar="METRES",
              help="GT: database images within this distance of the query (default: the run's "
                   "positive_dist_threshold, else 25).")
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
