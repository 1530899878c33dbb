"""`vpr ingest ...`: the offline stage's front ends."""

from __future__ import annotations

import click


@click.group("ingest")
def ingest_group() -> None:
    """Turn precomputed results, descriptors or images into lake tables."""


def register(group: click.Group) -> None:
    group.add_command(ingest_group)
