"""Score-matrix files into the lake: orientation stated, GT built, GTsoft masked (docs/methods.md §11).

Shared by `vpr ingest matrix` (one file) and `vpr ingest tutorial` (VPR_Tutorial's S
files, R x Q): each matrix is read, checked finite, turned Q x R by its stated `--layout`,
distances negated when asked, and the GT (file, tolerance or positions) built once for all.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import VprError
from ..lake import Lake
from ..settings.ingest import ScoresSettings
from ..slug import slugify
from .core import IngestReport, TechniqueMatrix, ingest
from .layout import LAYOUTS, check_layout, to_query_rows
from .positions import positions_table
from .protocol import BuiltGT, GtRequest, build_ground_truth, check_request
from .readers import finite_or_error, read_matrix, to_similarity
from .tutorial_gt import mask_soft


@dataclass
class MatrixFile:
    technique: str
    path: Path
    key: str | None = None  # the array of an .npz / .mat holding several


def read_oriented(path: Path, key: str | None, layout: str, distance: bool,
                  max_ratio: float | None = None) -> tuple[np.ndarray, str]:
    """The file's matrix as Q x R similarities, and a description of the conversions applied."""
    check_layout(layout, "--layout")
    matrix = read_matrix(path, key, max_ratio=max_ratio)
    finite_or_error(matrix, path, "scores")
    sim, conversion = to_similarity(to_query_rows(matrix, layout), distance=distance)
    steps = [s for s in (("transposed from refs x queries" if layout == "rq" else ""), conversion) if s]
    return sim, ", ".join(steps)


def apply_soft_mask(built: BuiltGT, tm: TechniqueMatrix) -> str | None:
    """Mask `tm`'s GTsoft-only pairs when the GT asks for it; the note to show, if any."""
    if built.soft_only is None:
        return None
    tm.similarity, n = mask_soft(np.asarray(tm.similarity), built.soft_only)
    tm.soft_masked = True
    tm.params = {**tm.params, "gt_soft": "mask", "soft_masked_pairs": n}
    return f"{tm.technique}: {n} GTsoft-only pair(s) set to the matrix minimum (--gt-soft mask)"


def positions_rows(built: BuiltGT, dataset: str):  # noqa: ANN201 - a pyarrow table or None
    if built.positions is None:
        return None
    return positions_table(slugify(dataset, "dataset"), *built.positions)


def ingest_matrix_files(lake: Lake, dataset: str, files: list[MatrixFile], req: GtRequest, *,
                        layout: str = ScoresSettings.layout, distance: bool = False, top_k: int | None = None,
                        wait: bool = True, source: str | None = None, what: str = "similarity matrix",
                        replace_names: bool = False, max_ratio: float | None = None) -> IngestReport:
    """Ingest each file as one technique of `dataset`, with the GT `req` asks for.

    `replace_names`: a name may take over an id the lake holds for another name
    (ingest.core.check_names). `max_ratio`: how far a compressed .npz member or .mat
    variable, scores and GT alike, may inflate (limits.py).
    """
    if layout not in LAYOUTS:
        check_layout(layout, "--layout")
    check_request(req)
    if not files:
        raise VprError(f"nothing to ingest into dataset {dataset}: no score matrix given")
    matrices: list[TechniqueMatrix] = []
    built: BuiltGT | None = None
    notes: list[str] = []
    for f in files:
        sim, conversion = read_oriented(f.path, f.key, layout, distance, max_ratio)
        if built is None:
            built = build_ground_truth(req, sim.shape[0], sim.shape[1], scores_layout=layout, max_ratio=max_ratio)
            notes += built.notes
        elif sim.shape != (built.gt.n_queries, built.gt.n_refs):
            raise VprError(f"{f.path}: matrix is {sim.shape[0]} x {sim.shape[1]} (as {layout}) but "
                           f"{files[0].path.name} is {built.gt.n_queries} x {built.gt.n_refs}")
        descriptor = f"{what} from {f.path.name}" + (f" ({conversion})" if conversion else "")
        tm = TechniqueMatrix(f.technique, sim, source=str(f.path), descriptor=descriptor,
                             params={"key": f.key, "distance": distance, "layout": layout})
        masked = apply_soft_mask(built, tm)
        if masked:
            notes.append(masked)
        matrices.append(tm)
    assert built is not None
    return ingest(lake, dataset, built.gt, matrices, source=source or str(files[0].path), replace_dataset=False,
                  wait=wait, notes=notes, top_k=top_k, protocol=built.protocol,
                  positions=positions_rows(built, dataset), replace_names=replace_names)
