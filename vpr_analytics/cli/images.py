"""`vpr ingest images`, `vpr fetch` and `vpr registry`: from image folders to the lake."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click
import polars as pl

from ..datasets.registry import DEFAULT_DATA_DIR, default_data_dir, get_entry, load_registry
from ..errors import VprError
from ..extractors import DEFAULT_TECHNIQUES
from ..ingest.top_k import check_top_k
from ..limits import DEFAULT_MAX_BYTES, MAX_PIXELS, parse_bytes
from .common import Context, emit, format_option, max_ratio_option, note, pass_ctx
from .gt_options import positions_options
from .ingest import replace_option, top_k_option
from .options import option

registry_option = option(
    "--registry", "registry_files", multiple=True, type=click.Path(path_type=Path),
    help="A TOML file of your own dataset entries (repeatable; also $VPR_REGISTRY).")
quiet_option = option("--quiet", "-q", is_flag=True, help="No progress bars.")
max_pixels_option = option(
    "--max-pixels", "max_pixels", type=click.IntRange(min=1), default=MAX_PIXELS, show_default=True,
    help="Refuse an image whose header says width x height is more than this (checked before decoding).")


def technique_list(single: tuple[str, ...], joined: str | None) -> list[str]:
    names: list[str] = []
    for part in [*single, *((joined or "").split(","))]:
        for name in part.split(","):
            if name.strip() and name.strip() not in names:
                names.append(name.strip())
    return names or list(DEFAULT_TECHNIQUES)


def parse_params(items: tuple[str, ...], weights: Path | None) -> dict[str, dict[str, Any]]:
    """`--param sad.width=32` -> {"sad": {"width": "32"}} (each extractor converts the types)."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key, eq, value = item.partition("=")
        technique, dot, name = key.partition(".")
        if not eq or not dot or not technique or not name:
            raise VprError(f"--param {item!r}: expected TECHNIQUE.NAME=VALUE, e.g. sad.width=32")
        out.setdefault(technique.strip(), {})[name.strip()] = value.strip()
    if weights is not None:
        out.setdefault("alexnet_conv3", {})["weights"] = str(weights)
    return out


@click.command("images")
@option("--dataset", "-d", "name", required=True, help="Registered dataset name (see `vpr registry`).")
@option("--data-dir", type=click.Path(path_type=Path), default=None,
              help=f"Folder holding the dataset's folder (default: $VPR_DATA_DIR or {DEFAULT_DATA_DIR}).")
@option("--technique", "-t", "technique", multiple=True, help="Technique (repeatable).")
@option("--techniques", default=None, help=f"Comma-separated techniques (default: {','.join(DEFAULT_TECHNIQUES)}).")
@option("--param", "params", multiple=True, metavar="TECH.NAME=VALUE",
              help="A technique parameter over the registry's (repeatable), e.g. hog.preset=vprbench.")
@option("--weights", type=click.Path(path_type=Path), default=None, help="AlexNet weights file for alexnet_conv3.")
@option("--prefix", default="", help="Prefix of the technique ids in the lake (e.g. img_).")
@option("--into", "into", default=None, help="Lake dataset id (default: the registry name).")
@option("--workers", type=click.IntRange(min=1), default=None, help="Worker processes (default: every core).")
@option("--no-cache", is_flag=True, help="Describe every image again, ignoring cached descriptors.")
@option("--replace-dataset", is_flag=True, help="Replace everything the lake holds for the dataset.")
@top_k_option
@replace_option
@max_pixels_option
@max_ratio_option
@positions_options
@registry_option
@quiet_option
@format_option
@pass_ctx
def images_command(ctx: Context, name: str, data_dir: Path | None, technique: tuple[str, ...], techniques: str | None,
                   params: tuple[str, ...], weights: Path | None, prefix: str, into: str | None, workers: int | None,
                   no_cache: bool, replace_dataset: bool, top_k: int | None, replace_names: bool, max_pixels: int,
                   max_ratio: float, query_positions: Path | None, ref_positions: Path | None, radius: float | None,
                   registry_files: tuple[Path, ...], quiet: bool, fmt: str) -> None:
    """Describe a registered dataset's images with each technique and ingest the similarity matrices."""
    from ..ingest.images import ingest_images

    check_top_k(top_k)  # before describing any image

    entry = get_entry(name, registry_files)
    report, runs = ingest_images(
        ctx.lake, entry, data_dir or default_data_dir(), technique_list(technique, techniques),
        overrides=parse_params(params, weights), prefix=prefix, dataset=into, workers=workers,
        progress=not quiet, use_cache=not no_cache, replace_dataset=replace_dataset, wait=not ctx.no_wait,
        top_k=top_k, replace_names=replace_names, max_pixels=max_pixels, max_ratio=max_ratio,
        query_positions=query_positions, ref_positions=ref_positions, radius=radius,
    )
    for text in report.notes:
        note(text)
    from ..analytics.metrics import technique_accuracy

    accuracy = technique_accuracy(ctx.engine, report.dataset)
    acc = dict(zip(accuracy["technique"].to_list(), accuracy["accuracy"].to_list(), strict=True))
    emit(pl.DataFrame({
        "dataset": [report.dataset] * len(runs),
        "technique": [r.technique for r in runs],
        "n_queries": [report.n_queries] * len(runs),
        "n_refs": [report.n_refs] * len(runs),
        "described": [r.n_described for r in runs],
        "cached": [r.n_cached for r in runs],
        "encode_seconds": [r.encode_seconds for r in runs],
        "match_seconds": [r.match_seconds for r in runs],
        "accuracy": [acc.get(r.technique) for r in runs],
    }), fmt, title=f"ingested {entry.title} into {ctx.lake_root}")


@click.command("fetch")
@click.argument("name")
@option("--dest", type=click.Path(path_type=Path), default=None,
              help=f"Where to unpack (default: $VPR_DATA_DIR or {DEFAULT_DATA_DIR}).")
@option("--source", "source", type=int, default=None, help="Use only the N-th downloadable source (0-based).")
@option("--max-bytes", "max_bytes", default=None, metavar="SIZE",
              help="Most the download and the unpacked files may take, e.g. 20G (default: the size the registry "
                   f"declares for the source, else {DEFAULT_MAX_BYTES >> 30}G).")
@max_ratio_option
@registry_option
@quiet_option
def fetch_command(name: str, dest: Path | None, source: int | None, max_bytes: str | None, max_ratio: float,
                  registry_files: tuple[Path, ...], quiet: bool) -> None:
    """Download a registered dataset (resumable, checksum-verified) and unpack it safely."""
    from ..datasets.fetch import fetch

    limit = parse_bytes(max_bytes) if max_bytes is not None else None
    entry = get_entry(name, registry_files)
    folder = fetch(entry, dest or default_data_dir(), source=source, progress=not quiet, max_bytes=limit,
                   max_ratio=max_ratio)
    click.echo(f"{entry.name}: {folder}")
    if entry.citation:
        note(f"please cite: {entry.citation}")


@click.command("registry")
@registry_option
@format_option
def registry_command(registry_files: tuple[Path, ...], fmt: str) -> None:
    """List the datasets `vpr ingest images` and `vpr fetch` know."""
    entries = load_registry(registry_files).values()
    emit(pl.DataFrame({
        "dataset": [e.name for e in entries],
        "title": [e.title for e in entries],
        "folders": [list(e.folders) for e in entries],
        "queries": [e.queries for e in entries],
        "refs": [e.refs for e in entries],
        "gt": [e.gt_rule + (f" +-{e.gt_n}" if e.gt_n is not None else f" {e.gt_file}") for e in entries],
        "downloadable": [any(s.kind == "archive" for s in e.sources) for e in entries],
        "origin": [e.origin for e in entries],
    }).sort("dataset"), fmt, columns=["dataset", "title", "queries", "refs", "gt", "downloadable"])


def register(group: click.Group) -> None:
    from .ingest import ingest_group

    ingest_group.add_command(images_command)
    group.add_command(fetch_command)
    group.add_command(registry_command)
