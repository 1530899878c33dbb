"""Options that state a score matrix's orientation and how the GT is built (docs/methods.md §11).

`layout_option` gives --layout qr|rq; `gt_request_options` gathers --gt, --gt-tolerance,
--gt-layout, --gt-key, --gt-soft, --query-positions, --ref-positions, --radius and
--frame-aligned into one `GtRequest` argument `gt`; `positions_options` gives the
positions and radius alone (image ingest, whose GT otherwise comes from the registry).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

PathArg = click.Path(path_type=Path)


class LayoutType(click.ParamType):
    """qr or rq; `auto` (no longer accepted) gets an error that says why and what to pass."""

    name = "qr|rq"

    def __init__(self, flag: str):
        self.flag = flag

    def get_metavar(self, param: click.Parameter, ctx: click.Context | None = None) -> str:  # type: ignore[override]
        return "[qr|rq]"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> str:
        from ..ingest.layout import check_layout

        return check_layout(str(value), self.flag)  # a VprError: one `Error:` line, exit 1


def layout_option(default: str) -> Callable[..., Any]:
    return click.option(
        "--layout", type=LayoutType("--layout"), default=default, show_default=True,
        help="Orientation of the score matrix, stated, never guessed: qr = rows are queries, "
             "rq = rows are references (VPR_Tutorial's S = DB x Q).")


def positions_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """--query-positions / --ref-positions / --radius."""
    f = click.option("--radius", type=click.FloatRange(min=0), default=None, metavar="METRES",
                     help="GT from positions: refs within this distance of the query, inclusive "
                          "(default 25).")(f)
    f = click.option("--ref-positions", type=PathArg, default=None,
                     help="Reference positions: CSV x,y (image order) or name,x,y, a list of file names "
                          "@utm_east@utm_north@..., or a folder of such images.")(f)
    f = click.option("--query-positions", type=PathArg, default=None,
                     help="Query positions (as --ref-positions). With both, GT(q) = refs within --radius "
                          "metres, and the positions are stored for radius sweeps.")(f)
    return f


def gt_request_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """Every GT option, passed to the command as one `gt` (a GtRequest)."""

    @functools.wraps(f)
    def wrapper(*args: Any, gt_path: Path | None, gt_tolerance: int | None, gt_layout: str | None,
                gt_key: str | None, gt_soft: str, query_positions: Path | None, ref_positions: Path | None,
                radius: float | None, frame_aligned: bool, **kw: Any) -> Any:
        from ..ingest.protocol import GtRequest, check_request

        req = GtRequest(path=gt_path, tolerance=gt_tolerance, layout=gt_layout, key=gt_key, soft=gt_soft,
                        query_positions=query_positions, ref_positions=ref_positions, radius=radius,
                        frame_aligned=frame_aligned)
        check_request(req)  # before any file is read
        return f(*args, gt=req, **kw)

    g: Callable[..., Any] = wrapper
    g = click.option("--frame-aligned", is_flag=True,
                     help="Query i and reference i show the same place (frame-aligned sequences): allows "
                          "`vpr metrics --sweep tolerance=...` with a GT file that is not 'same index +- n'.")(g)
    g = positions_options(g)
    g = click.option("--gt-soft", type=click.Choice(["ignore", "mask"]), default="ignore", show_default=True,
                     help="VPR_Tutorial GTsoft: ignore it, or mask = pairs in GTsoft but not GThard are "
                          "'don't care' (their similarity set to the matrix minimum).")(g)
    g = click.option("--gt-key", default=None,
                     help="Array of an .npz / .mat GT file (default: GThard, a struct field such as GT.GThard "
                          "included, else the single one).")(g)
    g = click.option("--gt-layout", type=LayoutType("--gt-layout"), default=None,
                     help="Orientation of a boolean GT matrix: qr (queries x refs) or rq (refs x queries). "
                          "Default: rq for VPR_Tutorial GThard/GTsoft files, else the score matrix's "
                          "--layout (qr where there is none).")(g)
    g = click.option("--gt-tolerance", type=click.IntRange(min=0), default=None,
                     help="No GT file: query i matches refs i-N..i+N (aligned sequences).")(g)
    g = click.option("--gt", "gt_path", type=PathArg, default=None,
                     help="GT: VPR-Bench .npy, boolean matrix .npy/.npz/.mat (VPR_Tutorial GThard/GTsoft, as "
                          "variables or struct fields), or CSV of query_id,ref_id pairs.")(g)
    return g
