"""Options that state a score matrix's orientation and how the GT is built (docs/methods.md §11).

Every one is generated from its declaration in vpr_analytics/settings/ingest.py:
`layout_option` gives --layout qr|rq (`ScoresSettings`, or a format's own settings class);
`gt_request_options` gathers --gt, --gt-tolerance, --gt-layout, --gt-key, --gt-soft,
--query-positions, --ref-positions, --radius and --frame-aligned into one `GtRequest`
argument `gt`; `positions_options` gives the positions and radius alone (image ingest,
whose GT otherwise comes from the registry).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from ..settings import GtRequest, ScoresSettings, Settings
from .options import settings_options

PathArg = click.Path(path_type=Path)
LAYOUT_FIELDS = ("layout", "gt_layout")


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


def layout_types(cls: type[Settings]) -> dict[str, LayoutType]:
    """The layout settings of `cls` parsed by LayoutType (its message for `auto`)."""
    specs = cls.specs()
    return {n: LayoutType(specs[n].flag) for n in specs if n in LAYOUT_FIELDS or specs[n].flag == "--gt-layout"}


def layout_option(cls: type[Settings] = ScoresSettings) -> Callable[..., Any]:
    """--layout of `cls` (default ScoresSettings: qr), passed to the command as `layout`."""
    return settings_options(cls, into=None, only=["layout"], types=layout_types(cls))


def positions_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """--query-positions / --ref-positions / --radius, each passed as its own keyword."""
    return settings_options(GtRequest, into=None, only=["query_positions", "ref_positions", "radius"])(f)


def gt_request_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """Every GT option, passed to the command as one `gt` (a GtRequest), checked before any file is read."""
    return settings_options(GtRequest, into="gt", types=layout_types(GtRequest), check=_check_request)(f)


def _check_request(req: GtRequest) -> None:
    from ..ingest.protocol import check_request

    check_request(req)
