"""Image ingest: a registered dataset's image folders -> descriptors -> similarity matrices -> lake.

Extraction uses every core and the lake's `descriptors` cache; the matrices then go
through the common `ingest` (one atomic write), and the cache is refreshed afterwards.
Nothing is written before every image was read, so an unreadable image leaves the lake
as it was.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..datasets.registry import DatasetEntry
from ..errors import VprError
from ..extractors import create
from ..extractors.base import Extractor
from ..extractors.image_files import check_image_sizes
from ..extractors.parallel import describe_files
from ..lake import Lake
from ..limits import MAX_PIXELS
from ..progress import Progress
from ..slug import slugify
from .core import IngestReport, TechniqueMatrix, check_names, existing_ground_truth, ingest, technique_ids
from .descriptor_cache import ImageFile, read_cached, write_cache
from .ground_truth import GroundTruth
from .positions import positions_table
from .protocol import GtRequest, build_ground_truth
from .readers import read_ground_truth


@dataclass
class TechniqueRun:
    technique: str  # id in the lake (prefix + name)
    extractor: str
    n_described: int
    n_cached: int
    encode_seconds: float | None  # mean per described image
    match_seconds: float  # per query, against every reference


@dataclass
class ImageSet:
    root: Path
    queries: list[ImageFile]
    refs: list[ImageFile]


def image_set(entry: DatasetEntry, data_dir: Path) -> ImageSet:
    """The dataset's query and reference files, sorted as the registry says."""
    root = entry.locate(data_dir)
    sides = []
    for side, rel in (("query", entry.queries), ("ref", entry.refs)):
        folder = root / rel
        paths = entry.list_images(folder)
        if not paths:
            raise VprError(f"{folder}: no images matching {', '.join(entry.globs)} (dataset {entry.name})")
        sides.append([ImageFile.of(side, i, p, folder) for i, p in enumerate(paths)])
    return ImageSet(root, sides[0], sides[1])


def ground_truth(entry: DatasetEntry, root: Path, n_queries: int, n_refs: int, notes: list[str],
                 max_ratio: float | None = None) -> GroundTruth:
    """The GT the registry's rule gives for these image counts."""
    if entry.gt_rule == "tolerance":
        assert entry.gt_n is not None
        if n_queries != n_refs:
            notes.append(f"{entry.name}: {n_queries} queries but {n_refs} references; GT +-{entry.gt_n} "
                         "assumes frame i of both sides shows the same place")
        return GroundTruth.tolerance(n_queries, n_refs, entry.gt_n, source=f"{entry.name}: same frame +-{entry.gt_n}")
    assert entry.gt_file is not None
    gt = read_ground_truth(root / entry.gt_file, n_queries, n_refs, notes=notes, max_ratio=max_ratio)
    if gt.n_queries != n_queries:
        raise VprError(f"{root / entry.gt_file}: ground truth covers {gt.n_queries} queries but "
                       f"{root / entry.queries} holds {n_queries} images")
    return gt


def make_extractors(entry: DatasetEntry, techniques: list[str], overrides: dict[str, dict[str, Any]]) -> dict[str, Extractor]:
    """Technique name -> extractor with the registry's per-dataset parameters, then the overrides."""
    out = {}
    for name in techniques:
        params = {**entry.params.get(name, {}), **overrides.get(name, {})}
        try:
            out[name] = create(name, **params)
        except VprError as exc:
            if entry.params.get(name):
                raise VprError(f"{exc} (parameters from {entry.origin} datasets.{entry.name}.params.{name} "
                               "and the command line)") from None
            raise
    return out


def describe_side(lake: Lake, dataset: str, extractor: Extractor, files: list[ImageFile], cached: dict,
                  *, workers: int | None, progress: bool, max_pixels: int = MAX_PIXELS) -> tuple[np.ndarray, int]:
    """Descriptors of one side's files (cache first), and how many were described anew."""
    missing = [f for f in files if (f.side, f.image_id) not in cached]
    fresh = (describe_files(extractor, [f.path for f in missing], workers=workers, progress=progress,
                            label=f"{extractor.name} {files[0].side}", max_pixels=max_pixels) if missing else None)
    dim = fresh.shape[1] if fresh is not None else len(next(iter(cached.values())))
    desc = np.empty((len(files), dim), dtype=np.float32)
    if fresh is not None:
        desc[[f.image_id for f in missing]] = fresh
    for f in files:
        if (f.side, f.image_id) in cached:
            vec = cached[(f.side, f.image_id)]
            if vec.shape != (dim,):
                raise VprError(f"descriptor cache of {dataset}/{extractor.name}: {f.name} has {vec.size} values, "
                               f"expected {dim}; rerun with --no-cache")
            desc[f.image_id] = vec
    return desc, len(missing)


def ingest_images(
    lake: Lake,
    entry: DatasetEntry,
    data_dir: Path,
    techniques: list[str],
    *,
    overrides: dict[str, dict[str, Any]] | None = None,
    prefix: str = "",
    dataset: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    use_cache: bool = True,
    replace_dataset: bool = False,
    wait: bool = True,
    top_k: int | None = None,
    replace_names: bool = False,
    max_pixels: int = MAX_PIXELS,
    max_ratio: float | None = None,
    query_positions: Path | None = None,
    ref_positions: Path | None = None,
    radius: float | None = None,
) -> tuple[IngestReport, list[TechniqueRun]]:
    """Describe and match the dataset's images with each technique and ingest the matrices.

    Techniques are added to (or replace their namesakes in) the lake's dataset when its
    GT is the same; `replace_dataset` replaces the whole dataset instead. Names are
    checked against the lake's before any image is described (`replace_names`: see
    `ingest.core.check_names`); so are the dimensions of every image (`max_pixels`). With
    `query_positions` and `ref_positions` the GT is the refs within `radius` metres
    (default 25) instead of the registry's rule, and the positions are stored.
    """
    if not techniques:
        raise VprError("no technique given (e.g. --techniques hog,cohog,sad)")
    dataset_name = dataset or entry.name
    dataset = slugify(dataset_name, "dataset")
    technique_ids([prefix + name for name in techniques])
    if check_names(lake, dataset_name, [prefix + name for name in techniques], replace=replace_names,
                   keeps_dataset=not replace_dataset):
        replace_dataset = True
    extractors = make_extractors(entry, techniques, overrides or {})
    images = image_set(entry, Path(data_dir))
    check_image_sizes([f.path for f in images.queries + images.refs], max_pixels)
    notes: list[str] = []
    protocol, positions = None, None
    if query_positions is not None or ref_positions is not None or radius is not None:
        built = build_ground_truth(GtRequest(query_positions=query_positions, ref_positions=ref_positions,
                                             radius=radius), len(images.queries), len(images.refs),
                                   query_names=[f.name for f in images.queries], ref_names=[f.name for f in images.refs],
                                   max_ratio=max_ratio)
        gt, protocol, notes = built.gt, built.protocol, built.notes
        positions = positions_table(dataset, *built.positions) if built.positions else None
        notes.append(f"{entry.name}: GT from positions instead of the registry's rule ({entry.gt_rule})")
    else:
        gt = ground_truth(entry, images.root, len(images.queries), len(images.refs), notes, max_ratio)
    if not replace_dataset:
        old = existing_ground_truth(lake, dataset)
        if old is not None and not old.same_pairs(gt):
            raise VprError(f"dataset {dataset} is already in lake {lake.root} with a different ground truth; "
                           "pass --replace-dataset to replace it (or --into ID for another dataset id)")
    matrices, runs, cache = [], [], {}
    for name, ext in extractors.items():
        files = images.queries + images.refs
        cached = read_cached(lake, dataset, name, ext.params_hash, files) if use_cache else {}
        t0 = time.perf_counter()
        q_desc, n_q = describe_side(lake, dataset, ext, images.queries, cached, workers=workers, progress=progress,
                                    max_pixels=max_pixels)
        r_desc, n_r = describe_side(lake, dataset, ext, images.refs, cached, workers=workers, progress=progress,
                                    max_pixels=max_pixels)
        t1 = time.perf_counter()
        with Progress(None, f"{name}: matching {len(images.queries)} x {len(images.refs)}", enabled=progress):
            sim = ext.similarity(q_desc, r_desc)
        t2 = time.perf_counter()
        n_new = n_q + n_r
        run = TechniqueRun(prefix + name, name, n_new, len(files) - n_new,
                           (t1 - t0) / n_new if n_new else None, (t2 - t1) / len(images.queries))
        runs.append(run)
        matrices.append(TechniqueMatrix(
            run.technique, sim, source=str(images.root),
            descriptor=f"{name} from images ({ext.describe_params()})",
            encode_seconds=run.encode_seconds, match_seconds=run.match_seconds,
            params={**ext.params, "extractor": name, "params_hash": ext.params_hash},
        ))
        cache[name] = ([(images.queries, q_desc), (images.refs, r_desc)], ext.params_hash, n_new)
        del q_desc, r_desc
    report = ingest(lake, dataset_name, gt, matrices, source=f"images {images.root}",
                    replace_dataset=replace_dataset, wait=wait, notes=notes, top_k=top_k, progress=progress,
                    replace_names=replace_names, protocol=protocol, positions=positions)
    del matrices
    # the ingest may have replaced the dataset, cache partition included: write what is missing or new
    stale = {name: (parts, h) for name, (parts, h, n_new) in cache.items()
             if n_new or not lake.has_partition("descriptors", dataset=dataset, technique=name)}
    if stale:
        write_cache(lake, dataset, stale, wait=wait)
    return report, runs
