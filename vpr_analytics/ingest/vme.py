"""VPR-methods-evaluation outputs: descriptors, image lists with UTM names, GT by radius.

VPR-methods-evaluation (`main.py ... --save_descriptors`) writes into its run folder
`logs/<log_dir>/<timestamp>/`: `queries_descriptors.npy` and `database_descriptors.npy`
(float32, N x D, in image order), `info.log` (whose "Arguments: Namespace(...)" line holds
`database_folder`, `queries_folder`, `positive_dist_threshold`, `method`, ...) and
`debug.log`. It does not write the image lists: it reads each folder's images from
`<folder>_images_paths.txt` when that file exists, else as `sorted(glob(folder/**/*.jpg))`,
and takes the UTM east / north from each file name `@<east>@<north>@...`. The positives of a
query are the database images within `positive_dist_threshold` metres (default 25); it
ranks with faiss IndexFlatL2, so the similarity here is minus the L2 distance.

The image lists are found, in this order: `--queries-list` / `--database-list` (text
files, one name per line), `--queries-folder` / `--database-folder` (read for their names
only, as that tool reads them), `queries_images_paths.txt` / `database_images_paths.txt`
in the run folder, and last the folders named in info.log.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass
from pathlib import Path

from ..errors import VprError
from ..lake import Lake
from ..slug import slugify
from .core import IngestReport, TechniqueMatrix, ingest
from .descriptors import similarity_matrix
from .positions import (
    DEFAULT_RADIUS,
    from_names,
    gt_from_positions,
    names_in_folder,
    positions_table,
    read_name_list,
)
from .protocol import Protocol
from .readers import read_descriptors

QUERIES_FILE = "queries_descriptors.npy"
DATABASE_FILE = "database_descriptors.npy"
INFO_LOG = "info.log"
VME_SUFFIXES = (".jpg",)  # what its read_images_paths globs when no *_images_paths.txt exists


@dataclass
class VmeRun:
    folder: Path
    queries: Path  # descriptors
    database: Path
    arguments: dict[str, object]  # from info.log (empty when absent)


def _argument(text: str, name: str) -> object | None:
    """The value of `name=...` in a printed argparse Namespace (a Python literal), or None."""
    m = re.search(rf"\b{re.escape(name)}=('(?:[^'\\]|\\.)*'|\"(?:[^\"\\]|\\.)*\"|\[[^\]]*\]|[^,)]+)", text)
    if m is None:
        return None
    try:
        return ast.literal_eval(m.group(1).strip())
    except (ValueError, SyntaxError):
        return m.group(1).strip()


def read_arguments(log: Path) -> dict[str, object]:
    """The arguments of the run as info.log prints them (`Arguments: Namespace(...)`)."""
    try:
        text = log.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise VprError(f"{log}: cannot read ({exc.strerror or exc})") from None
    line = next((ln for ln in text.splitlines() if "Arguments: Namespace(" in ln), None)
    if line is None:
        return {}
    names = ("database_folder", "queries_folder", "positive_dist_threshold", "method", "backbone",
             "descriptors_dimension", "image_size")
    return {n: v for n in names if (v := _argument(line, n)) is not None}


def locate_run(folder: Path) -> VmeRun:
    if not folder.is_dir():
        raise VprError(f"{folder}: no such folder (expected a VPR-methods-evaluation run folder holding "
                       f"{QUERIES_FILE} and {DATABASE_FILE})")
    missing = [n for n in (QUERIES_FILE, DATABASE_FILE) if not (folder / n).is_file()]
    if missing:
        raise VprError(f"{folder}: no {' or '.join(missing)} (run VPR-methods-evaluation's main.py with "
                       "--save_descriptors)")
    log = folder / INFO_LOG
    return VmeRun(folder, folder / QUERIES_FILE, folder / DATABASE_FILE, read_arguments(log) if log.is_file() else {})


def image_names_of_folder(images: Path) -> list[str]:
    """The names VPR-methods-evaluation reads for a folder: its *_images_paths.txt, else **/*.jpg sorted."""
    listed = images.parent / f"{images.name}_images_paths.txt"
    if listed.is_file():
        return read_name_list(listed)
    if not images.is_dir():
        raise VprError(f"{images}: no such folder (and no {listed.name} beside it)")
    names = names_in_folder(images, VME_SUFFIXES)
    if not names:
        raise VprError(f"{images}: no .jpg images (VPR-methods-evaluation reads **/*.jpg)")
    return names


def _logged_folder(run: VmeRun, key: str) -> Path | None:
    value = run.arguments.get(key)
    if not isinstance(value, str) or not value:
        return None
    path = Path(value)
    if path.is_absolute():
        return path
    # the tool runs from its repository root, which holds logs/<log_dir>/<timestamp>/
    candidates = [run.folder.parents[i] / path for i in (2,) if len(run.folder.parents) > i] + [Path.cwd() / path]
    for c in candidates:
        if c.is_dir() or (c.parent / f"{c.name}_images_paths.txt").is_file():
            return c
    return candidates[0]


def image_names(run: VmeRun, side: str, listed: Path | None, folder: Path | None) -> tuple[list[str], str]:
    """The image names of `side` ("queries" or "database") in descriptor order, and where they came from."""
    if listed is not None:
        return read_name_list(listed), str(listed)
    if folder is not None:
        return image_names_of_folder(folder), str(folder)
    here = run.folder / f"{side}_images_paths.txt"
    if here.is_file():
        return read_name_list(here), str(here)
    logged = _logged_folder(run, f"{side}_folder")
    if logged is not None:
        try:
            return image_names_of_folder(logged), str(logged)
        except VprError as exc:
            raise VprError(f"{exc} (the {side}_folder of {run.folder / INFO_LOG}); pass --{side}-list or "
                           f"--{side}-folder") from None
    raise VprError(f"{run.folder}: cannot tell the {side} images' names: pass --{side}-list FILE (one name per "
                   f"line) or --{side}-folder DIR (read for names only), or put {side}_images_paths.txt in the "
                   f"run folder")


def ingest_vme(lake: Lake, folder: Path | str, dataset: str, technique: str | None = None, *,
               queries_list: Path | None = None, database_list: Path | None = None,
               queries_folder: Path | None = None, database_folder: Path | None = None,
               radius: float | None = None, top_k: int | None = None, wait: bool = True,
               replace_names: bool = False, max_ratio: float | None = None) -> IngestReport:
    """Ingest one VPR-methods-evaluation run: similarity = minus L2, GT = refs within `radius` metres.

    `radius` defaults to the run's positive_dist_threshold (info.log), else 25 m; the
    technique id to the run's method. The technique is added to (or replaces its namesake
    in) a dataset already in the lake with the same GT. `replace_names`: a name may take
    over an id the lake holds for another name (ingest.core.check_names); `max_ratio`
    bounds the descriptor files as for `ingest descriptors`.
    """
    run = locate_run(Path(folder))
    notes: list[str] = []
    if technique is None:
        method = run.arguments.get("method")
        if not isinstance(method, str) or not method:
            raise VprError(f"{run.folder}: name the technique with --technique (no method in {INFO_LOG})")
        technique = method
    q_desc = read_descriptors(run.queries, max_ratio=max_ratio)
    r_desc = read_descriptors(run.database, max_ratio=max_ratio)
    sides = []
    for side, desc, listed, images in (("queries", q_desc, queries_list, queries_folder),
                                       ("database", r_desc, database_list, database_folder)):
        names, origin = image_names(run, side, listed, images)
        if len(names) != desc.shape[0]:
            raise VprError(f"{origin}: {len(names)} {side} image names but {run.folder / (side + '_descriptors.npy')} "
                           f"holds {desc.shape[0]} descriptors (they must be in the same order)")
        sides.append(from_names(names, "query" if side == "queries" else "ref", origin))
    if radius is None:
        logged = run.arguments.get("positive_dist_threshold")
        radius = float(logged) if isinstance(logged, int | float) and not isinstance(logged, bool) else DEFAULT_RADIUS
        notes.append(f"GT radius {radius:g} m ({'from ' + INFO_LOG if isinstance(logged, int | float) else 'default'})")
    sim = similarity_matrix(q_desc, r_desc, metric="l2", query_source=run.queries, ref_source=run.database)
    gt = gt_from_positions(sides[0], sides[1], radius)
    with_gt = int(len(set(gt.query_ids.tolist())))
    notes.append(f"{with_gt} of {gt.n_queries} queries have a database image within {radius:g} m")
    params = {"metric": "l2", "dim": int(q_desc.shape[1]), "radius": radius,
              **{k: v for k, v in run.arguments.items() if k in ("method", "backbone", "descriptors_dimension")}}
    tm = TechniqueMatrix(technique, sim, source=str(run.folder),
                         descriptor=f"VPR-methods-evaluation descriptors ({run.arguments.get('method', 'unknown method')}), "
                                    "l2 distance negated", params=params)
    del q_desc, r_desc
    return ingest(lake, dataset, gt, [tm], source=f"vme {run.folder}", replace_dataset=False, wait=wait, notes=notes,
                  top_k=top_k, protocol=Protocol(gt_radius=radius), replace_names=replace_names,
                  positions=positions_table(slugify(dataset, "dataset"), sides[0], sides[1]))
