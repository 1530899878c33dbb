"""The settings of the ingest front ends that state a matrix's orientation and how the GT is
built (docs/methods.md §11), each declared once: `GtRequest` (every GT option of `ingest
matrix` and `ingest descriptors`; positions and radius on `ingest images` too),
`ScoresSettings` (the score matrix's layout), `StorageSettings` (top-K storage),
`TutorialSettings` and `VmeSettings` (the same settings with the defaults of those formats).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .base import Settings, like, setting

LAYOUTS = ("qr", "rq")  # stated, never guessed: qr = rows are queries, rq = rows are references
# (a layout is checked where it is used, by ingest.layout.check_layout, which explains `auto`)
SOFT_GT = ("ignore", "mask")
DEFAULT_RADIUS = 25.0  # metres: the GT from positions when no --radius is given


@dataclass(frozen=True)
class GtRequest(Settings):
    """What the user said about the GT: a file, a tolerance, or positions (see ingest.protocol)."""

    path: Path | None = setting(
        None, "GT: VPR-Bench .npy, boolean matrix .npy/.npz/.mat (VPR_Tutorial GThard/GTsoft, as variables or "
              "struct fields), or CSV of query_id,ref_id pairs.", kind=Path, flag="--gt")
    tolerance: int | None = setting(None, "No GT file: query i matches refs i-N..i+N (aligned sequences).",
                                    kind=int, low=0, flag="--gt-tolerance")
    layout: str | None = setting(
        None, "Orientation of a boolean GT matrix: qr (queries x refs) or rq (refs x queries). Default: rq for "
              "VPR_Tutorial GThard/GTsoft files, else the score matrix's --layout (qr where there is none).",
        kind=str, flag="--gt-layout")
    key: str | None = setting(None, "Array of an .npz / .mat GT file (default: GThard, a struct field such as "
                                    "GT.GThard included, else the single one).", kind=str, flag="--gt-key")
    soft: str = setting("ignore", "VPR_Tutorial GTsoft: ignore it, or mask = pairs in GTsoft but not GThard are "
                                  "'don't care' (their similarity set to the matrix minimum).",
                        choices=SOFT_GT, flag="--gt-soft")
    query_positions: Path | None = setting(
        None, "Query positions (as --ref-positions). With both, GT(q) = refs within --radius metres, and the "
              "positions are stored for radius sweeps.", kind=Path)
    ref_positions: Path | None = setting(
        None, "Reference positions: CSV x,y (image order) or name,x,y, a list of file names "
              "@utm_east@utm_north@..., or a folder of such images.", kind=Path)
    radius: float | None = setting(
        None, f"GT from positions: refs within this distance of the query, inclusive (default {DEFAULT_RADIUS:g}).",
        kind=float, low=0, metavar="METRES")
    frame_aligned: bool = setting(
        False, "Query i and reference i show the same place (frame-aligned sequences): allows "
               "`vpr metrics --sweep tolerance=...` with a GT file that is not 'same index +- n'.")

    @property
    def has_positions(self) -> bool:
        return self.query_positions is not None or self.ref_positions is not None


@dataclass(frozen=True)
class ScoresSettings(Settings):
    """How a score matrix file is laid out."""

    layout: str = setting("qr", "Orientation of the score matrix, stated, never guessed: qr = rows are queries, "
                                "rq = rows are references (VPR_Tutorial's S = DB x Q).")


@dataclass(frozen=True)
class StorageSettings(Settings):
    """How much of a score matrix the lake keeps (docs/methods.md §8)."""

    top_k: int | None = setting(
        None, "Keep only each query's K best references in `scores` (similarity desc, ties to the lowest ref id); "
              "outcomes still come from the full matrix, and score_stats keeps each query's min/max/count. "
              "Default: the full matrix.", kind=int, low=1, metavar="K",
        meaning="the number of best references kept per query")


@dataclass(frozen=True)
class TutorialSettings(Settings):
    """`vpr ingest tutorial`: VPR_Tutorial writes S and GThard / GTsoft refs x queries."""

    layout: str = like(ScoresSettings, "layout", default="rq")
    gt_layout: str = like(GtRequest, "layout", default="rq",
                          help="Orientation of GThard / GTsoft (VPR_Tutorial writes them refs x queries).")
    soft: str = like(GtRequest, "soft")
    frame_aligned: bool = like(GtRequest, "frame_aligned",
                               help="Query i and reference i show the same place: allows tolerance sweeps.")


@dataclass(frozen=True)
class VmeSettings(Settings):
    """`vpr ingest vme`: the GT by radius, the run's own threshold unless --radius is given."""

    radius: float | None = like(GtRequest, "radius", help="GT: database images within this distance of the query "
                                                          "(default: the run's positive_dist_threshold, else "
                                                          f"{DEFAULT_RADIUS:g}).")
