"""How numbers are shown to people (tables of the CLI and of the report): one rule.

Floats to 4 significant digits (0.7941, 12.16, 4.116e-05), NaN as NaN, infinities as inf;
everything stored or exported (CSV, JSON, Parquet) keeps full precision.
"""

from __future__ import annotations

import math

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
