"""Assembling a report: the registry of charts and tables, sections from the stored results the
lake holds (the rule: report/data.py), the provenance header, and the HTML file."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from types import ModuleType
from typing import Any

from .. import __version__
from ..atomic import write_atomically
from ..display import describe_protocol
from ..engine import Engine
from ..errors import VprError
from ..lake import Lake
from .data import ReportData
from .items import ChartItem, Entry, Section, TableItem, TextItem
from .marks import CURVE_POINTS, MAX_MARKS
from .page import Provenance, render_page
from .sections import (
    complementarity,
    confidence,
    findings,
    protocol,
    switchfuse,
    switchhit,
    techniques,
    voting,
)

SECTION_MODULES: list[ModuleType] = [findings, techniques, protocol, complementarity, switchhit, confidence,
                                     switchfuse, voting]


def registry() -> dict[str, Entry]:
    """Every chart and table the report knows, by name, in display order."""
    return {e.name: e for module in SECTION_MODULES for e in module.ENTRIES}


def chart_names() -> list[str]:
    return [name for name, e in registry().items() if e.kind == "chart"]


def _run(entry: Entry, data: ReportData, datasets: list[str]) -> list[ChartItem | TableItem | TextItem]:
    """The entry's items for `datasets`: a builder returns None (inputs absent), one chart (or
    a table's (title, frame[, note])), or a list of them (e.g. one per SwitchHit run)."""
    with warnings.catch_warnings():  # undefined metrics (NaN) show as such; the CLI notes them elsewhere
        warnings.simplefilter("ignore")
        built = entry.build(data, datasets)
    if built is None:
        return []
    many = built if isinstance(built, list) else [built]
    if entry.kind == "table":
        return [TableItem(entry.name, datasets, *t) for t in many]
    if entry.kind == "text":
        return [TextItem(entry.name, datasets, *t) for t in many]
    return [ChartItem(entry.name, datasets, c) for c in many]


def build_entry(entry: Entry, data: ReportData) -> list[ChartItem | TableItem | TextItem]:
    """The items of one entry: for each dataset (per-dataset entries) or once for all."""
    groups = [[ds] for ds in data.datasets] if entry.per_dataset else [data.datasets]
    return [item for g in groups for item in _run(entry, data, g)]


def build_sections(data: ReportData) -> list[Section]:
    """Sections in order, each with the items whose inputs exist; empty sections are left out."""
    sections = []
    for module in SECTION_MODULES:
        sid, title, intro = module.SECTION
        section = Section(sid, title, intro)
        for entry in module.ENTRIES:
            section.items.extend(build_entry(entry, data))
        if section.items:
            sections.append(section)
    return sections


def build_chart(data: ReportData, name: str) -> Any:
    """One registered chart for the report's datasets (`vpr chart NAME`)."""
    entries = registry()
    if name not in entries or entries[name].kind != "chart":
        raise VprError(f"unknown chart {name!r}; `vpr chart --list` lists them: {', '.join(chart_names())}")
    entry = entries[name]
    if entry.per_dataset and len(data.datasets) != 1:
        raise VprError(f"chart {name} shows one dataset; pass exactly one --dataset")
    items = build_entry(entry, data)
    if not items:
        raise VprError(f"chart {name} has no inputs in the lake for {', '.join(data.datasets)}: "
                       f"it needs {entry.description} (run the analysis first, e.g. `vpr pipeline`)")
    item = items[0]
    assert isinstance(item, ChartItem)
    return item.chart


def provenance(data: ReportData, parameters: dict[str, str]) -> Provenance:
    rows = data.engine.query(
        "SELECT dataset, n_queries, n_refs, source, gt_kind, gt_variant, gt_tolerance, gt_radius, frame_aligned "
        "FROM datasets WHERE list_contains($datasets, dataset) ORDER BY dataset",
        {"datasets": data.datasets},
    ).to_dicts()
    for row in rows:
        row["techniques"] = data.techniques(row["dataset"])
        row["gt"] = describe_protocol(row)
    return Provenance(version=__version__, lake=_shown_path(data.lake.root),
                      generated=datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S UTC"), datasets=rows,
                      parameters=parameters)


def _shown_path(root: Path) -> str:
    """The lake as the header shows it: relative to the working directory when inside it."""
    path = root.resolve()
    try:
        return str(path.relative_to(Path.cwd().resolve())) or "."
    except ValueError:
        return str(path)


@dataclass
class ReportResult:
    path: Path
    n_bytes: int
    sections: list[str]
    n_charts: int
    n_tables: int
    notes: list[str]  # results not stored or out of date (see ReportData.notes)


def check_datasets(lake: Lake, datasets: list[str]) -> None:
    """Every dataset must be in the lake; an empty lake gets its own message."""
    known = lake.partition_values("datasets", "dataset")
    if not known:
        raise VprError(f"lake {lake.root} holds no dataset: nothing to report "
                       "(ingest one first, e.g. `vpr ingest vprbench ROOT --dataset NAME`, or run `vpr pipeline`)")
    missing = [d for d in datasets if d not in known]
    if missing:
        raise VprError(f"dataset {missing[0]!r} is not in lake {lake.root}; it holds: {', '.join(known)}")


def write_report(engine: Engine, lake: Lake, datasets: list[str], out: Path, *,
                 techniques: list[str] | None = None, parameters: dict[str, str] | None = None) -> ReportResult:
    """Build the report of `datasets` from the lake and write it to `out` (one HTML file)."""
    if not datasets:
        raise VprError("a report needs at least one --dataset")
    check_datasets(lake, datasets)
    data = ReportData(engine, lake, datasets, techniques)
    sections = build_sections(data)
    if not sections:
        raise VprError(f"nothing to report for {', '.join(datasets)}: the lake holds no stored results for them "
                       f"(the report shows what the analyses stored: run `vpr pipeline` or the analyses, e.g. "
                       f"`vpr metrics -d {datasets[0]}`)")
    params = {"report datasets": ", ".join(datasets),
              "techniques": ", ".join(techniques) if techniques else "all in the lake",
              "display": f"at most {MAX_MARKS:,} marks and {CURVE_POINTS} points per curve per chart "
                         "(thinned or aggregated where a chart says so); analysis settings in each chart's subtitle",
              **(parameters or {})}
    text = render_page(sections, provenance(data, params))
    write_atomically(out, text)  # a temporary file, then one rename: never half a report
    items = [i for s in sections for i in s.items]
    return ReportResult(out, out.stat().st_size, [s.id for s in sections],
                        sum(isinstance(i, ChartItem) for i in items), sum(isinstance(i, TableItem) for i in items),
                        data.notes)
