"""`vpr report` (the offline HTML report), `vpr chart NAME` (one chart to html/svg/png) and
`vpr pipeline` (fetch, ingest, every analysis, then the report: behind `make report`)."""

from __future__ import annotations

from pathlib import Path

import click

from ..atomic import write_atomically
from ..errors import VprError
from ..report.build import build_chart, chart_names, check_datasets, registry, write_report
from ..report.data import ReportData
from ..report.page import single_chart_page
from ..report.render import EXPORT_FORMATS, to_png, to_svg
from ..slug import slugify
from .common import Context, note, pass_ctx
from .options import dataset_option, option
from .pipeline import pipeline_command


def _names(values: tuple[str, ...]) -> list[str]:
    return [p.strip() for v in values for p in v.split(",") if p.strip()]


def _techniques(ctx: Context, datasets: list[str], names: tuple[str, ...]) -> list[str] | None:
    """The --techniques given (slugged, each in at least one dataset), or None for all."""
    wanted = _names(names)
    if not wanted:
        return None
    slugs = [slugify(n, "technique") for n in wanted]
    known = {t for ds in datasets for t in ctx.lake.partition_values("techniques", "technique", dataset=ds)}
    unknown = [n for n, s in zip(wanted, slugs, strict=True) if s not in known]
    if unknown:
        raise VprError(f"unknown technique {unknown[0]!r}: in none of {', '.join(datasets)}; "
                       f"they have: {', '.join(sorted(known))}")
    return list(dict.fromkeys(slugs))


def _datasets(ctx: Context, names: tuple[str, ...]) -> list[str]:
    """Dataset slugs, each checked to be in the lake (an empty or missing lake says so)."""
    dss = list(dict.fromkeys(slugify(d, "dataset") for d in _names(names)))
    check_datasets(ctx.lake, dss)
    return dss


@click.command("report")
@dataset_option(multiple=True)
@option("--techniques", "-t", "techniques", multiple=True,
              help="Only these techniques (comma-separated or repeated; default: all).")
@option("--out", "out", type=click.Path(path_type=Path), default=Path("report.html"), show_default=True,
              help="HTML file to write.")
@pass_ctx
def report_command(ctx: Context, datasets: tuple[str, ...], techniques: tuple[str, ...], out: Path) -> None:
    """Write one self-contained HTML report (opens offline) of what the lake holds for the datasets.

    The report shows only stored results, as the analyses wrote them: the recommendation (`vpr
    recommend`) and findings (`vpr
    leaderboard`), techniques (`vpr metrics`), protocol (`vpr metrics --sweep`),
    complementarity (`vpr complementarity`, `oracle`, `complementarity bounds` over the
    datasets), SwitchHit, SwitchFuse and voting; a section appears when its tables exist, and
    a note says what is missing or out of date. `vpr pipeline` runs them all.

    Example: vpr report --dataset corridor --dataset spedtest --out report.html
    """
    dss = _datasets(ctx, datasets)
    result = write_report(ctx.engine, ctx.lake, dss, out, techniques=_techniques(ctx, dss, techniques))
    for text in result.notes:
        note(text)
    note(f"wrote {result.path} ({result.n_bytes / 1e6:.2f} MB): sections {', '.join(result.sections)}; "
         f"{result.n_charts} charts, {result.n_tables} tables")


@click.command("chart")
@click.argument("name", required=False)
@dataset_option(multiple=True, required=False, help="Dataset id (repeat for charts across datasets).")
@option("--techniques", "-t", "techniques", multiple=True, help="Only these techniques.")
@option("--out", "out", type=click.Path(path_type=Path), help="Output file: .html, .svg or .png.")
@option("--list", "list_names", is_flag=True, help="List the chart names and what each needs.")
@pass_ctx
def chart_command(ctx: Context, name: str | None, datasets: tuple[str, ...], techniques: tuple[str, ...],
                  out: Path | None, list_names: bool) -> None:
    """Export one chart of the report: vpr chart NAME --dataset D --out FILE.(html|svg|png).

    Example: vpr chart complementarity-heatmap --dataset corridor --out c.svg
    """
    if list_names:
        entries = registry()
        for chart in chart_names():
            entry = entries[chart]
            scope = "one dataset" if entry.per_dataset else "one or more datasets"
            click.echo(f"{chart:26s} {entry.section:16s} {entry.description} ({scope})")
        return
    if not name:
        raise VprError("give a chart NAME (see `vpr chart --list`)")
    if name not in chart_names():
        raise VprError(f"unknown chart {name!r}; `vpr chart --list` lists them: {', '.join(chart_names())}")
    if not datasets:
        raise VprError(f"chart {name} needs --dataset D")
    if out is None:
        raise VprError("give --out FILE.html, FILE.svg or FILE.png")
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in EXPORT_FORMATS:
        raise VprError(f"--out {out}: the file must end in {', '.join('.' + f for f in EXPORT_FORMATS)}")
    dss = _datasets(ctx, datasets)
    data = ReportData(ctx.engine, ctx.lake, dss, _techniques(ctx, dss, techniques))
    chart = build_chart(data, name)
    if fmt == "svg":
        write_atomically(out, to_svg(chart))
    elif fmt == "png":
        write_atomically(out, to_png(chart))
    else:
        write_atomically(out, single_chart_page(chart, f"{name} ({', '.join(dss)})"))
    note(f"wrote {out} ({out.stat().st_size / 1e3:.0f} kB)")


def register(group: click.Group) -> None:
    group.add_command(report_command)
    group.add_command(chart_command)
    group.add_command(pipeline_command)
