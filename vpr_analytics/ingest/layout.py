"""Orientation of score and GT matrices: stated by the user, never guessed (docs/methods.md §11).

`qr`: rows are queries, columns references (Q x R, the lake's layout). `rq`: rows are
references (R x Q, as VPR_Tutorial writes S = DB x Q and GThard / GTsoft). A matrix whose
shape only fits transposed is refused with both shapes and the flags that state the
layout; nothing is transposed silently.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import VprError

LAYOUTS = ("qr", "rq")
WORDS = {"qr": "queries x refs", "rq": "refs x queries"}


def check_layout(value: str, flag: str) -> str:
    """`value` when it names a layout; `auto` (once accepted by --gt-layout) is refused."""
    if value == "auto":
        raise VprError(f"{flag} auto is no longer accepted: the orientation is stated, never guessed; "
                       f"pass {flag} qr (rows are queries) or {flag} rq (rows are references), "
                       "see docs/methods.md §11")
    if value not in LAYOUTS:
        raise VprError(f"{flag} must be qr (rows are queries) or rq (rows are references), got {value!r}")
    return value


def to_query_rows(matrix: np.ndarray, layout: str) -> np.ndarray:
    """The matrix as Q x R: itself for `qr`, its transpose for `rq`."""
    return matrix.T if check_layout(layout, "--layout") == "rq" else matrix


def gt_to_query_rows(gt: np.ndarray, layout: str, n_queries: int, n_refs: int, source: Path | str,
                     scores_layout: str | None = None) -> np.ndarray:
    """A GT matrix stored in `layout` as Q x R, after checking it fits the scores' Q x R.

    A GT that fits only transposed is refused naming both shapes and the two flags
    (`scores_layout` is the score matrix's stated layout, when there is one).
    """
    check_layout(layout, "--gt-layout")
    a = gt.T if layout == "rq" else gt
    if a.shape == (n_queries, n_refs):
        return a
    shape = f"{gt.shape[0]} x {gt.shape[1]}" if gt.ndim == 2 else str(gt.shape)
    wanted = (n_queries, n_refs) if layout == "qr" else (n_refs, n_queries)
    stated = f" (--layout {scores_layout})" if scores_layout else ""
    scores = f"{n_queries} queries x {n_refs} refs"
    if gt.ndim == 2 and gt.shape == wanted[::-1] and n_queries != n_refs:
        raise VprError(
            f"{source}: GT matrix is {shape} but the scores{stated} are {scores}, so as --gt-layout {layout} "
            f"({WORDS[layout]}) the GT should be {wanted[0]} x {wanted[1]}: it fits only transposed. "
            "State the orientation: --layout qr|rq for the score matrix, --gt-layout qr|rq for the GT "
            "(docs/methods.md §11)")
    raise VprError(f"{source}: GT matrix is {shape} (as {layout}) but the scores{stated} are {scores}")


def check_gt_queries(gt_queries: int, n_queries: int, n_refs: int, source: str, scores_layout: str | None) -> None:
    """Refuse a score matrix (read as Q x R) when the GT's query count is its ref count instead."""
    if gt_queries == n_queries or gt_queries != n_refs or n_queries == n_refs:
        return
    stated = f" read as --layout {scores_layout}" if scores_layout else ""
    raise VprError(
        f"{source}: the ground truth has {gt_queries} queries but the score matrix{stated} is {n_queries} queries "
        f"x {n_refs} refs: it fits only transposed. State the orientation: --layout qr|rq for the score matrix "
        "(docs/methods.md §11)")
