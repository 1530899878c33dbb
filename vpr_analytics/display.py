"""How numbers are shown to people (tables of the CLI and of the report): one rule.

Floats to 4 significant digits (0.7941, 12.16, 4.116e-05), NaN as NaN, infinities as inf;
everything stored or exported (CSV, JSON, Parquet) keeps full precision.
"""

from __future__ import annotations

import math
from typing import Any

SIG_DIGITS = 4


def format_float(value: float, digits: int = SIG_DIGITS) -> str:
    """`value` with `digits` significant digits (0 as 0)."""
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    if value == 0:
        return "0"
    return f"{value:.{digits}g}"


def format_value(value: Any, *, missing: str = "null", separator: str = ";", max_chars: int | None = None) -> str:
    """One table cell: floats to 4 significant digits, booleans as true/false, lists joined by
    `separator`, None as `missing`, text cut to `max_chars` (with an ellipsis) when given."""
    if value is None:
        return missing
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return format_float(value)
    if isinstance(value, list):
        return separator.join(format_value(v, missing=missing, separator=separator) for v in value)
    text = str(value)
    return text if max_chars is None or len(text) <= max_chars else text[: max_chars - 1] + "…"


def describe_protocol(row: dict[str, Any]) -> str:
    """One line: how the dataset's GT was built (for `vpr datasets` readers and the report header)."""
    parts = [str(row.get("gt_kind") or "GT")]
    variant = row.get("gt_variant")
    if variant:
        parts.append("GThard, GTsoft masked" if variant == "soft_mask" else "hard")
    if row.get("gt_tolerance") is not None:
        parts.append(f"same index +-{row['gt_tolerance']}")
    if row.get("gt_radius") is not None:
        parts.append(f"radius {row['gt_radius']:g} m")
    if row.get("frame_aligned"):
        parts.append("frame-aligned")
    return ", ".join(parts)
