"""Turning altair charts into what a page or a file holds, offline, with vl-convert.

The report page inlines the Vega runtime once (`vega_runtime`: Vega, Vega-Lite and Vega-Embed,
about 0.9 MB; vl-convert's bundle of Vega alone comes out empty, so the full one is used) and
one Vega spec per chart, compiled from Vega-Lite here at build time so compile errors surface
in Python and the page only renders. Single charts export to SVG, PNG or the same page.
"""

from __future__ import annotations

import json
from functools import cache
from typing import Any

import altair as alt
import vl_convert

from ..errors import VprError

EXPORT_FORMATS = ("html", "svg", "png")


def vegalite_version() -> str | None:
    """The Vega-Lite version altair writes specs for, when vl-convert has it (else its default)."""
    wanted = ".".join(alt.SCHEMA_VERSION.lstrip("v").split(".")[:2])
    return wanted if wanted in vl_convert.get_vegalite_versions() else None


def chart_spec(chart: Any) -> dict[str, Any]:
    """The Vega-Lite spec (a dict with the data inlined) of an altair chart."""
    return chart.to_dict()


def to_vega(chart: Any) -> dict[str, Any]:
    """The chart compiled to a Vega spec (what the page's runtime renders)."""
    try:
        return vl_convert.vegalite_to_vega(chart_spec(chart), vl_version=vegalite_version())
    except ValueError as exc:  # vl-convert reports compile errors as ValueError
        raise VprError(f"chart could not be compiled to Vega: {str(exc).splitlines()[0]}") from None


@cache
def vega_runtime() -> str:
    """Vega-Embed (with Vega and Vega-Lite) as one inline script body, defining `window.vegaEmbed`."""
    return vl_convert.javascript_bundle("window.vegaEmbed = vegaEmbed;")


def json_for_script(value: Any) -> str:
    """JSON safe to put inside a <script> element (no `</` can close it early)."""
    return json.dumps(value, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


def to_svg(chart: Any) -> str:
    return vl_convert.vegalite_to_svg(chart_spec(chart), vl_version=vegalite_version())


def to_png(chart: Any, scale: float = 2.0) -> bytes:
    return vl_convert.vegalite_to_png(chart_spec(chart), vl_version=vegalite_version(), scale=scale)
