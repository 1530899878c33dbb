"""How a dataset's GT was built, and building it from what the user gave (docs/methods.md §11).

Every ingest front end that takes a GT from the user (matrix, descriptors, tutorial, vme,
images with positions) turns a `GtRequest` into a `BuiltGT`: the GT pairs, the protocol to
record in `datasets` (GT variant, tolerance, radius, frame alignment), the GTsoft-only
pairs to mask, and the positions to store.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import VprError
from ..settings.ingest import DEFAULT_RADIUS, ScoresSettings
from ..settings.ingest import GtRequest as GtRequest
from .ground_truth import GroundTruth
from .layout import check_gt_queries
from .positions import Positions, align, gt_from_positions, read_positions
from .readers import read_ground_truth
from .tutorial_gt import soft_only

VARIANTS = ("hard", "soft_mask")


@dataclass
class Protocol:
    """The columns of `datasets` that say how correct is judged (null = unknown)."""

    gt_variant: str = "hard"
    gt_tolerance: int | None = None
    gt_radius: float | None = None
    frame_aligned: bool | None = None

    def row(self) -> dict[str, Any]:
        return {"gt_variant": self.gt_variant, "gt_tolerance": self.gt_tolerance, "gt_radius": self.gt_radius,
                "frame_aligned": self.frame_aligned}

    def completed(self, gt: GroundTruth) -> Protocol:
        """With the tolerance detected when the GT is exactly "same index +- n" (not for radius GTs)."""
        tolerance = self.gt_tolerance
        if tolerance is None and self.gt_radius is None:
            tolerance = detect_tolerance(gt)
        aligned = True if (self.frame_aligned or tolerance is not None) else self.frame_aligned
        return Protocol(self.gt_variant, tolerance, self.gt_radius, aligned)


def detect_tolerance(gt: GroundTruth) -> int | None:
    """n when `gt` equals "query i matches refs i-n .. i+n" exactly, else None."""
    if gt.query_ids.size == 0:
        return None
    n = int(np.abs(gt.ref_ids.astype(np.int64) - gt.query_ids.astype(np.int64)).max())
    # every pair lies within +-n of its query and pairs are unique, so the GT is the rule exactly
    # when it has as many pairs as the rule: sum over q of |[q-n, q+n] & [0, R-1]| (nothing built)
    q = np.arange(gt.n_queries, dtype=np.int64)
    per_query = np.minimum(q + n, gt.n_refs - 1) - np.maximum(q - n, 0) + 1
    return n if int(np.clip(per_query, 0, None).sum()) == gt.query_ids.size else None


@dataclass
class BuiltGT:
    gt: GroundTruth
    protocol: Protocol
    soft_only: np.ndarray | None = None  # Q x R pairs whose similarity is masked (--gt-soft mask)
    positions: tuple[Positions, Positions] | None = None
    notes: list[str] = field(default_factory=list)


def check_request(req: GtRequest) -> None:
    """Refuse values out of range and contradictory options before any file is read."""
    req.validate()
    sources = [name for name, given in (("--gt FILE", req.path is not None),
                                        ("--gt-tolerance N", req.tolerance is not None)) if given]
    if len(sources) > 1:
        raise VprError("give only one of --gt FILE and --gt-tolerance N")
    if req.has_positions and (req.query_positions is None or req.ref_positions is None):
        raise VprError("give both --query-positions and --ref-positions (one file, list or folder per side)")
    if not sources and not req.has_positions:
        raise VprError("give exactly one of --gt FILE and --gt-tolerance N, or --query-positions and "
                       "--ref-positions (GT = refs within --radius metres)")
    if req.radius is not None and not req.has_positions:
        raise VprError("--radius needs --query-positions and --ref-positions")
    if req.radius is not None and sources:
        raise VprError(f"--radius builds the GT from positions; it cannot be combined with {sources[0]} "
                       "(positions given with a GT file are stored, for radius sweeps, without --radius)")
    if req.soft == "mask" and req.path is None:
        raise VprError("--gt-soft mask needs --gt FILE, a VPR_Tutorial .npz or .mat holding GThard and GTsoft")


def build_ground_truth(req: GtRequest, n_queries: int, n_refs: int, *, scores_layout: str = ScoresSettings.layout,
                       query_names: list[str] | None = None, ref_names: list[str] | None = None,
                       max_ratio: float | None = None) -> BuiltGT:
    """The GT the request asks for, for a Q x R score matrix (already queries x refs).

    `query_names` / `ref_names` (the image files, when the ingest knows them) match
    `name,x,y` positions by name; otherwise positions are taken in row order.
    `max_ratio` bounds how far a compressed GT array (.npz member, .mat variable) may
    inflate, GThard and GTsoft alike.
    """
    check_request(req)
    notes: list[str] = []
    positions = None
    if req.has_positions:
        assert req.query_positions is not None and req.ref_positions is not None
        q = align(read_positions(req.query_positions, "query"), n_queries, query_names)
        r = align(read_positions(req.ref_positions, "ref"), n_refs, ref_names)
        positions = (q, r)
    if req.path is not None:
        gt = read_ground_truth(req.path, n_queries, n_refs, layout=req.layout, key=req.key, notes=notes,
                               scores_layout=scores_layout, max_ratio=max_ratio)
        protocol = Protocol(frame_aligned=True if req.frame_aligned else None)
    elif req.tolerance is not None:
        gt = GroundTruth.tolerance(n_queries, n_refs, req.tolerance)
        protocol = Protocol(gt_tolerance=req.tolerance, frame_aligned=True)
    else:
        assert positions is not None
        radius = DEFAULT_RADIUS if req.radius is None else float(req.radius)
        gt = gt_from_positions(positions[0], positions[1], radius)
        protocol = Protocol(gt_radius=radius, frame_aligned=True if req.frame_aligned else None)
        with_gt = int(np.unique(gt.query_ids).size)
        notes.append(f"GT from positions: refs within {radius:g} m; {with_gt} of {n_queries} queries have one")
    check_gt_queries(gt.n_queries, n_queries, n_refs, str(req.path), scores_layout)
    soft = None
    if req.soft == "mask":
        assert req.path is not None
        soft = soft_only(req.path, gt.matrix(), n_queries, n_refs, layout=req.layout, scores_layout=scores_layout,
                         max_ratio=max_ratio)
        protocol.gt_variant = "soft_mask"
    return BuiltGT(gt, protocol, soft, positions, notes)
