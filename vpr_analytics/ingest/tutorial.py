"""VPR_Tutorial's files: ground truth GThard / GTsoft and score matrices S (R x Q).

VPR_Tutorial (Schubert et al.) writes S = DB x Q (rows are references) and boolean
GThard and GTsoft of the same R x Q shape, in an .npz (keys GThard, GTsoft) or a MATLAB
.mat (variables GThard / GTsoft, or one struct variable such as `GT` with those fields).
Correct = the top-1 is in GThard. With `--gt-soft mask`, pairs in GTsoft but not in GThard
are "don't care": their similarity is replaced by the minimum of the whole matrix, as
VPR_Tutorial's evaluation does (docs/methods.md §11).

`vpr ingest tutorial PATH` takes one file holding S and the GT, or a folder holding a GT
file and one or more score files named `S.*` or `S_<technique>.*`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import VprError
from ..lake import Lake
from ..settings.ingest import TutorialSettings
from .arrays import named_arrays
from .core import IngestReport
from .matrices import MatrixFile, ingest_matrix_files
from .protocol import GtRequest
from .readers import MATRIX_SUFFIXES
from .tutorial_gt import GT_SUFFIXES, HARD, SCORE_KEY, SOFT, find_name
from .tutorial_gt import mask_soft as mask_soft

# --- `vpr ingest tutorial`: locating S and the GT -------------------------------------------------

@dataclass
class TutorialFiles:
    gt: Path
    scores: dict[str, Path]  # technique id ("" = named by --technique) -> score file (S is the
    # variable `S` of a file that also holds the GT)


def _gt_files(files: list[Path], max_ratio: float | None) -> tuple[list[Path], list[str]]:
    """The files holding GThard, and the problems of those that could not be read."""
    found, problems = [], []
    for p in files:
        if p.suffix.lower() in GT_SUFFIXES:
            try:
                if find_name(named_arrays(p, p.suffix.lower(), max_ratio), HARD, p) is not None:
                    found.append(p)
            except VprError as exc:
                problems.append(str(exc))
    return found, problems


def locate(path: Path, max_ratio: float | None = None) -> TutorialFiles:
    """The GT file and score file(s) of a VPR_Tutorial output: one file, or a folder."""
    if not path.exists():
        raise VprError(f"{path}: no such file or folder")
    if path.is_file():
        suffix = path.suffix.lower()
        if suffix not in GT_SUFFIXES:
            raise VprError(f"{path}: a single VPR_Tutorial file must be .npz or .mat holding {SCORE_KEY}, "
                           f"{HARD} (and {SOFT}); pass the folder to read S and the GT from separate files")
        return TutorialFiles(gt=path, scores={"": path})
    files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in MATRIX_SUFFIXES)
    gts, problems = _gt_files(files, max_ratio)
    if not gts and problems:
        raise VprError(problems[0])  # a GT file that cannot be read (or is hostile) says so
    if not gts:
        raise VprError(f"{path}: no ground truth: expected an .npz or .mat file holding {HARD} "
                       f"(e.g. GT.npz or gt.mat), found: {', '.join(p.name for p in files) or 'no array file'}")
    if len(gts) > 1:
        raise VprError(f"{path}: several files hold {HARD} ({', '.join(p.name for p in gts)}); "
                       "pass the file holding S and the GT, or keep one GT file in the folder")
    scores: dict[str, Path] = {}
    for p in files:
        stem = p.stem
        if stem.lower() == SCORE_KEY.lower():
            tid = ""
        elif stem[:2].lower() == "s_" and len(stem) > 2:
            tid = stem[2:]
        else:
            continue
        if tid in scores:
            raise VprError(f"{path}: {scores[tid].name} and {p.name} both give scores of "
                           f"{'the technique' if not tid else tid}; keep one")
        scores[tid] = p
    if not scores:
        if _holds_score(gts[0], max_ratio):
            return TutorialFiles(gt=gts[0], scores={"": gts[0]})
        raise VprError(f"{path}: no score matrix: expected S.npy (or S.npz, S.mat, S.csv, S.parquet) or one "
                       f"S_<technique>.* file per technique, found: {', '.join(p.name for p in files)}")
    return TutorialFiles(gt=gts[0], scores=scores)


def _holds_score(path: Path, max_ratio: float | None) -> bool:
    try:
        return SCORE_KEY in named_arrays(path, path.suffix.lower(), max_ratio)
    except VprError:
        return False


def ingest_tutorial(lake: Lake, path: Path | str, dataset: str, technique: str | None, *,
                    layout: str = TutorialSettings.layout, gt_layout: str | None = None,
                    soft: str = TutorialSettings.soft,
                    key: str | None = None, distance: bool = False, frame_aligned: bool = TutorialSettings.frame_aligned,
                    top_k: int | None = None, wait: bool = True, replace_names: bool = False,
                    max_ratio: float | None = None) -> IngestReport:
    """Ingest a VPR_Tutorial output (a file holding S and the GT, or a folder; see `locate`).

    S is R x Q (`layout` rq) unless stated otherwise; GThard decides correctness, and with
    `soft` = "mask" GTsoft-only pairs are set to the matrix minimum. Techniques come from
    the file names `S_<technique>.*`; a plain `S` needs `technique`. `replace_names` and
    `max_ratio` as for `ingest_matrix_files`.
    """
    path = Path(path)
    found = locate(path, max_ratio)
    files = []
    for tid, score_path in sorted(found.scores.items()):
        if tid and technique is not None and len(found.scores) > 1:
            raise VprError(f"{path}: --technique names a single score matrix, but the folder holds "
                           f"{', '.join(p.name for p in found.scores.values())}, named by their files")
        name = technique if technique is not None else tid
        if not name:
            raise VprError(f"{score_path}: name its technique with --technique (or name the file S_<technique>"
                           f"{score_path.suffix})")
        files.append(MatrixFile(name, score_path, key if key is not None else (SCORE_KEY if score_path == found.gt else None)))
    req = GtRequest(path=found.gt, layout=gt_layout, soft=soft, frame_aligned=frame_aligned)
    return ingest_matrix_files(lake, dataset, files, req, layout=layout, distance=distance, top_k=top_k, wait=wait,
                               source=f"VPR_Tutorial {path}", what="VPR_Tutorial S", replace_names=replace_names,
                               max_ratio=max_ratio)
