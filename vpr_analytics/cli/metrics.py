"""`vpr metrics`: per-technique metrics of SPEC section 1."""

from __future__ import annotations

import click


def register(group: click.Group) -> None:
    del group  # filled in by the metrics work
