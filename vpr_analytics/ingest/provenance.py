"""Where a dataset in the lake came from, and whether that is what a run asks for.

`vpr pipeline` reuses a dataset the lake holds only when it came from the same kind of
source (the embedded sample, a VPR-Bench tree, image folders), the same place, and holds
every technique asked for; otherwise it stops and says so (pass --reingest to replace it).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..engine import Engine
from .sample import SAMPLE_SOURCE
from .vprbench import DESCRIPTOR as VPRBENCH_DESCRIPTOR

IMAGES_PREFIX = "images "  # ingest_images records its datasets as "images <root>"
KIND_NAMES = {"sample": "the embedded sample", "vprbench": "VPR-Bench precomputed matches",
              "images": "image folders", "other": "matrix or descriptor files"}


@dataclass(frozen=True)
class Provenance:
    kind: str  # sample | vprbench | images | other
    where: str  # the source as ingest records it: a VPR-Bench root, an image root, a file ...
    techniques: tuple[str, ...]

    def describe(self) -> str:
        place = "" if self.kind == "sample" else f" at {self.where}"
        return (f"{KIND_NAMES[self.kind]}{place} ({len(self.techniques)} technique(s): "
                f"{', '.join(self.techniques) or 'none'})")


def classify(source: str, descriptors: list[str]) -> tuple[str, str]:
    """(kind, where) of a dataset from its `datasets.source` and its techniques' descriptors."""
    if source == SAMPLE_SOURCE:
        return "sample", source
    if source.startswith(IMAGES_PREFIX):
        return "images", source[len(IMAGES_PREFIX):]
    if descriptors and all(d == VPRBENCH_DESCRIPTOR for d in descriptors):
        return "vprbench", source
    return "other", source


def lake_provenance(engine: Engine, dataset: str) -> Provenance | None:
    """Provenance of `dataset` as the lake records it (None when the lake does not hold it)."""
    meta = engine.query("SELECT source FROM datasets WHERE dataset = $d", {"d": dataset})
    if meta.height != 1:
        return None
    techs = engine.query("SELECT technique, descriptor FROM techniques WHERE dataset = $d ORDER BY technique",
                         {"d": dataset})
    kind, where = classify(str(meta["source"][0]), techs["descriptor"].to_list())
    return Provenance(kind, where, tuple(techs["technique"].to_list()))


def same_place(a: str, b: str) -> bool:
    """Two recorded sources name the same place (paths compared resolved from here)."""
    if a == b:
        return True
    try:
        return Path(a).resolve() == Path(b).resolve()
    except (OSError, RuntimeError, ValueError):
        return False


def mismatch(have: Provenance, want: Provenance) -> str | None:
    """Why the lake's dataset is not what a run asks for (None: it is, reuse it)."""
    if have.kind != want.kind or (want.kind != "sample" and not same_place(have.where, want.where)):
        return "it came from a different source"
    missing = [t for t in want.techniques if t not in have.techniques]
    if missing:
        return f"it lacks technique(s) {', '.join(missing)}"
    return None
