"""Techniques that turn images into similarity matrices, found by name.

Third-party techniques plug in through the entry point group `vpr_analytics.extractors`
(`name = "package.module:ExtractorClass"`, a subclass of `base.Extractor`); the built-in
ones are also listed here, so they work before the package's entry points are installed.
"""

from __future__ import annotations

import importlib
from functools import cache
from importlib.metadata import entry_points
from typing import Any

from ..errors import VprError
from .base import Extractor

ENTRY_POINT_GROUP = "vpr_analytics.extractors"
BUILTIN: dict[str, str] = {
    "hog": "vpr_analytics.extractors.hog:HogExtractor",
    "hog_vprbench": "vpr_analytics.extractors.hog:HogVprbenchExtractor",
    "cohog": "vpr_analytics.extractors.cohog:CohogExtractor",
    "sad": "vpr_analytics.extractors.sad:SadExtractor",
    "alexnet_conv3": "vpr_analytics.extractors.alexnet:AlexnetConv3Extractor",
}
DEFAULT_TECHNIQUES = ("hog", "cohog", "sad")


@cache
def available() -> dict[str, str]:
    """Technique name -> "module:Class", entry points first, built-ins filling the gaps."""
    found = {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}
    return {**BUILTIN, **found}


def extractor_class(name: str) -> type[Extractor]:
    target = available().get(name)
    if target is None:
        raise VprError(f"unknown technique {name!r} for image ingest; known: {', '.join(sorted(available()))}")
    module, _, attr = target.partition(":")
    try:
        cls = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise VprError(f"technique {name}: cannot load {target} ({type(exc).__name__}: {exc})") from None
    if not (isinstance(cls, type) and issubclass(cls, Extractor)):
        raise VprError(f"technique {name}: {target} is not a vpr_analytics.extractors.base.Extractor subclass")
    return cls


def create(name: str, **params: Any) -> Extractor:
    """An extractor by technique name, with `params` over its defaults (each checked)."""
    return extractor_class(name)(**params)


__all__ = ["BUILTIN", "DEFAULT_TECHNIQUES", "Extractor", "available", "create", "extractor_class"]
