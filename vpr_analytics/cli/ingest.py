"""`vpr ingest ...`: the offline stage's front ends."""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import VprError
from ..ingest.core import IngestReport, TechniqueMatrix, ingest
from ..ingest.ground_truth import GroundTruth
from ..ingest.readers import (
    GT_LAYOUTS,
    finite_or_error,
    read_descriptors,
    read_ground_truth,
    read_matrix,
    to_similarity,
)
from ..ingest.top_k import check_top_k
from .common import Context, max_ratio_option, note, pass_ctx

PathArg = click.Path(path_type=Path)


@click.group("ingest")
def ingest_group() -> None:
    """Turn precomputed results, descriptors, images or the embedded sample into lake tables."""


def gt_options(f):  # type: ignore[no-untyped-def]
    """--gt / --gt-tolerance / --gt-layout / --gt-key, shared by `matrix` and `descriptors`."""
    f = click.option("--gt-key", default=None, help="Array of a .npz GT file (default: the single one, else GThard).")(f)
    f = click.option("--gt-layout", type=click.Choice(GT_LAYOUTS), default="auto", show_default=True,
                     help="Boolean GT matrix as queries x refs (qr), refs x queries (rq), or auto: "
                          "R x Q is transposed, square is taken as qr.")(f)
    f = click.option("--gt-tolerance", type=click.IntRange(min=0), default=None,
                     help="No GT file: query i matches refs i-N..i+N (aligned sequences).")(f)
    f = click.option("--gt", "gt_path", type=PathArg, default=None,
                     help="GT: VPR-Bench .npy, boolean matrix .npy/.npz, or CSV of query_id,ref_id pairs.")(f)
    return f


top_k_option = click.option(
    "--top-k", "top_k", type=int, default=None, metavar="K",
    help="Keep only each query's K best references in `scores` (similarity desc, ties to the lowest "
         "ref id); outcomes still come from the full matrix, and score_stats keeps each query's "
         "min/max/count. Default: the full matrix.")


replace_option = click.option(
    "--replace", "replace_names", is_flag=True,
    help="Let a name take over an id the lake holds for a different name (e.g. -d caf_ over 'café', "
         "-t 'Net VLAD' over 'net_vlad'): what is stored under the id is replaced. Without it such a name is refused.")


def build_gt(gt_path: Path | None, tolerance: int | None, layout: str, key: str | None,
             n_queries: int, n_refs: int, notes: list[str], max_ratio: float | None = None) -> GroundTruth:
    if (gt_path is None) == (tolerance is None):
        raise VprError("give exactly one of --gt FILE and --gt-tolerance N")
    if tolerance is not None:
        return GroundTruth.tolerance(n_queries, n_refs, tolerance)
    assert gt_path is not None
    return read_ground_truth(gt_path, n_queries, n_refs, layout=layout, key=key, notes=notes, max_ratio=max_ratio)


def report(rep: IngestReport) -> None:
    """The short summary: dataset, size, techniques, rows written (stdout), notes (stderr)."""
    click.echo(f"ingested dataset {rep.dataset}: {rep.n_queries} queries x {rep.n_refs} refs, "
               f"{len(rep.techniques)} technique(s): {', '.join(rep.techniques)}")
    click.echo("rows written: " + ", ".join(f"{t} {n}" for t, n in rep.rows.items()))
    for text in rep.notes:
        note(text)


@ingest_group.command("vprbench")
@click.argument("root", type=PathArg)
@click.option("--dataset", "-d", required=True, help="Dataset folder name (matched by slug: SPEDTEST = spedtest).")
@click.option("--technique", "-t", "techniques", multiple=True,
              help="Technique folder to load (repeatable; default: every technique found).")
@click.option("--replace-dataset", is_flag=True,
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
@click.option("--dataset", "-d", required=True, help="Dataset id (stored as its slug).")
@click.option("--technique", "-t", required=True, help="Technique id (stored as its slug).")
@gt_options
@click.option("--key", default=None, help="Array of a .npz SCORES file (default: the single one).")
@click.option("--distance", is_flag=True, help="SCORES are distances (smaller = more similar): negate them.")
@top_k_option
@replace_option
@max_ratio_option
@pass_ctx
def matrix_command(ctx: Context, scores: Path, dataset: str, technique: str, gt_path: Path | None,
                   gt_tolerance: int | None, gt_layout: str, gt_key: str | None, key: str | None,
                   distance: bool, top_k: int | None, replace_names: bool, max_ratio: float) -> None:
    """Ingest one technique's Q x R score matrix (.npy, .npz, .csv, .parquet).

    A CSV is long format when its header is query_id,ref_id,similarity (one row per pair,
    every pair once), else wide: one row per query, one column per reference, with a
    header row of names or none.
    """
    check_top_k(top_k)
    matrix = read_matrix(scores, key, max_ratio=max_ratio)
    finite_or_error(matrix, scores, "scores")
    sim, conversion = to_similarity(matrix, distance=distance)
    notes: list[str] = []
    gt = build_gt(gt_path, gt_tolerance, gt_layout, gt_key, sim.shape[0], sim.shape[1], notes, max_ratio)
    descriptor = f"similarity matrix from {scores.name}" + (f" ({conversion})" if conversion else "")
    tm = TechniqueMatrix(technique, sim, source=str(scores), descriptor=descriptor,
                         params={"key": key, "distance": distance})
    report(ingest(ctx.lake, dataset, gt, [tm], source=str(scores), replace_dataset=False,
                  wait=not ctx.no_wait, notes=notes, top_k=top_k, replace_names=replace_names))


@ingest_group.command("descriptors")
@click.option("--dataset", "-d", required=True, help="Dataset id (stored as its slug).")
@click.option("--technique", "-t", required=True, help="Technique id (stored as its slug).")
@click.option("--queries", "queries", type=PathArg, required=True, help="Query descriptors, Q x D (.npy, .npz, .mat).")
@click.option("--refs", "refs", type=PathArg, required=True, help="Reference descriptors, R x D (.npy, .npz, .mat).")
@gt_options
@click.option("--metric", type=click.Choice(["cosine", "l2"]), default="cosine", show_default=True,
              help="cosine similarity, or l2 = minus the Euclidean distance.")
@click.option("--key", default=None, help="Variable of .npz/.mat descriptor files (default: the single one).")
@top_k_option
@replace_option
@max_ratio_option
@pass_ctx
def descriptors_command(ctx: Context, dataset: str, technique: str, queries: Path, refs: Path,
                        gt_path: Path | None, gt_tolerance: int | None, gt_layout: str, gt_key: str | None,
                        metric: str, key: str | None, top_k: int | None, replace_names: bool, max_ratio: float) -> None:
    """Ingest a technique from query and reference descriptors (similarity computed in blocks)."""
    check_top_k(top_k)
    from ..ingest.descriptors import similarity_matrix

    q = read_descriptors(queries, key, max_ratio=max_ratio)
    r = read_descriptors(refs, key, max_ratio=max_ratio)
    sim = similarity_matrix(q, r, metric=metric, query_source=queries, ref_source=refs)
    notes: list[str] = []
    gt = build_gt(gt_path, gt_tolerance, gt_layout, gt_key, sim.shape[0], sim.shape[1], notes, max_ratio)
    conversion = "cosine similarity" if metric == "cosine" else "l2 distance negated"
    tm = TechniqueMatrix(technique, sim, source=f"{queries} | {refs}",
                         descriptor=f"descriptors {queries.name} x {refs.name}, {conversion}",
                         params={"metric": metric, "key": key, "dim": int(q.shape[1])})
    report(ingest(ctx.lake, dataset, gt, [tm], source=f"{queries} | {refs}", replace_dataset=False,
                  wait=not ctx.no_wait, notes=notes, top_k=top_k, replace_names=replace_names))


def register(group: click.Group) -> None:
    group.add_command(ingest_group)
