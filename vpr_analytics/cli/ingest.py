"""`vpr ingest ...`: the offline stage's front ends."""

from __future__ import annotations

from pathlib import Path

import click

from ..ingest.core import IngestReport, TechniqueMatrix, ingest
from ..ingest.protocol import GtRequest
from ..ingest.readers import read_descriptors
from ..ingest.top_k import check_top_k
from ..settings import StorageSettings
from .common import Context, max_ratio_option, note, pass_ctx
from .gt_options import gt_request_options, layout_option
from .options import option, settings_options

PathArg = click.Path(path_type=Path)


@click.group("ingest")
def ingest_group() -> None:
    """Turn precomputed results, descriptors, images or the embedded sample into lake tables."""


top_k_option = settings_options(StorageSettings, into=None)  # --top-k K, passed as `top_k`


replace_option = option(
    "--replace", "replace_names", is_flag=True,
    help="Let a name take over an id the lake holds for a different name (e.g. -d caf_ over 'café', "
         "-t 'Net VLAD' over 'net_vlad'): what is stored under the id is replaced. Without it such a name is refused.")


def report(rep: IngestReport) -> None:
    """The short summary: dataset, size, techniques, rows written (stdout), notes (stderr)."""
    click.echo(f"ingested dataset {rep.dataset}: {rep.n_queries} queries x {rep.n_refs} refs, "
               f"{len(rep.techniques)} technique(s): {', '.join(rep.techniques)}")
    click.echo("rows written: " + ", ".join(f"{t} {n}" for t, n in rep.rows.items()))
    for text in rep.notes:
        note(text)


@ingest_group.command("vprbench")
@click.argument("root", type=PathArg)
@option("--dataset", "-d", required=True, help="Dataset folder name (matched by slug: SPEDTEST = spedtest).")
@option("--technique", "-t", "techniques", multiple=True,
              help="Technique folder to load (repeatable; default: every technique found).")
@option("--replace-dataset", is_flag=True,
              help="Replace everything the lake holds for the dataset (the default when no technique is named).")
@top_k_option
@replace_option
@pass_ctx
def vprbench_command(ctx: Context, root: Path, dataset: str, techniques: tuple[str, ...], replace_dataset: bool,
                     top_k: int | None, replace_names: bool) -> None:
    """Ingest a VPR-Bench tree: ROOT/datasets/NAME GT and ROOT/precomputed_matches/NAME/*."""
    from ..ingest.vprbench import ingest_vprbench

    check_top_k(top_k)
    report(ingest_vprbench(ctx.lake, root, dataset, list(techniques) or None, replace_dataset=replace_dataset or None,
                           wait=not ctx.no_wait, top_k=top_k, replace_names=replace_names))


@ingest_group.command("sample")
@top_k_option
@pass_ctx
def sample_command(ctx: Context, top_k: int | None) -> None:
    """Ingest the embedded sample: VPR-Bench's Corridor matrices of 10 techniques, as dataset corridor.

    Needs no download: the package ships it (MIT licence, citations in vpr_analytics/sample/).
    The lake gets the same scores and outcomes as `vpr ingest vprbench ROOT --dataset corridor`.
    """
    from ..ingest.sample import ingest_sample

    check_top_k(top_k)
    report(ingest_sample(ctx.lake, wait=not ctx.no_wait, top_k=top_k))


@ingest_group.command("matrix")
@click.argument("scores", type=PathArg)
@option("--dataset", "-d", required=True, help="Dataset id (stored as its slug).")
@option("--technique", "-t", required=True, help="Technique id (stored as its slug).")
@layout_option()
@gt_request_options
@option("--key", default=None, help="Array of a .npz or variable of a .mat SCORES file (default: the single one).")
@option("--distance", is_flag=True, help="SCORES are distances (smaller = more similar): negate them.")
@top_k_option
@replace_option
@max_ratio_option
@pass_ctx
def matrix_command(ctx: Context, scores: Path, dataset: str, technique: str, layout: str, gt: GtRequest,
                   key: str | None, distance: bool, top_k: int | None, replace_names: bool, max_ratio: float) -> None:
    """Ingest one technique's score matrix (.npy, .npz, .mat, .csv, .parquet), Q x R or, with --layout rq, R x Q.

    A CSV is long format when its header is query_id,ref_id,similarity (one row per pair,
    every pair once), else wide: one row per query, one column per reference, with a
    header row of names or none.
    """
    from ..ingest.matrices import MatrixFile, ingest_matrix_files

    check_top_k(top_k)
    report(ingest_matrix_files(ctx.lake, dataset, [MatrixFile(technique, scores, key)], gt, layout=layout,
                               distance=distance, top_k=top_k, wait=not ctx.no_wait, source=str(scores),
                               replace_names=replace_names, max_ratio=max_ratio))


@ingest_group.command("descriptors")
@option("--dataset", "-d", required=True, help="Dataset id (stored as its slug).")
@option("--technique", "-t", required=True, help="Technique id (stored as its slug).")
@option("--queries", "queries", type=PathArg, required=True, help="Query descriptors, Q x D (.npy, .npz, .mat).")
@option("--refs", "refs", type=PathArg, required=True, help="Reference descriptors, R x D (.npy, .npz, .mat).")
@gt_request_options
@option("--metric", type=click.Choice(["cosine", "l2"]), default="cosine", show_default=True,
              help="cosine similarity, or l2 = minus the Euclidean distance.")
@option("--key", default=None, help="Variable of .npz/.mat descriptor files (default: the single one).")
@top_k_option
@replace_option
@max_ratio_option
@pass_ctx
def descriptors_command(ctx: Context, dataset: str, technique: str, queries: Path, refs: Path,
                        gt: GtRequest, metric: str, key: str | None, top_k: int | None, replace_names: bool,
                        max_ratio: float) -> None:
    """Ingest a technique from query and reference descriptors (similarity computed in blocks)."""
    check_top_k(top_k)
    from ..ingest.descriptors import similarity_matrix
    from ..ingest.matrices import apply_soft_mask, positions_rows
    from ..ingest.protocol import build_ground_truth

    q = read_descriptors(queries, key, max_ratio=max_ratio)
    r = read_descriptors(refs, key, max_ratio=max_ratio)
    sim = similarity_matrix(q, r, metric=metric, query_source=queries, ref_source=refs)
    built = build_ground_truth(gt, sim.shape[0], sim.shape[1], max_ratio=max_ratio)
    conversion = "cosine similarity" if metric == "cosine" else "l2 distance negated"
    tm = TechniqueMatrix(technique, sim, source=f"{queries} | {refs}",
                         descriptor=f"descriptors {queries.name} x {refs.name}, {conversion}",
                         params={"metric": metric, "key": key, "dim": int(q.shape[1])})
    masked = apply_soft_mask(built, tm)
    report(ingest(ctx.lake, dataset, built.gt, [tm], source=f"{queries} | {refs}", replace_dataset=False,
                  wait=not ctx.no_wait, notes=built.notes + ([masked] if masked else []), top_k=top_k,
                  protocol=built.protocol, positions=positions_rows(built, dataset), replace_names=replace_names))


def register(group: click.Group) -> None:
    group.add_command(ingest_group)
