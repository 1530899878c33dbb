"""The report as one self-contained HTML file that opens offline.

No script, style, font or image is fetched: the Vega-Embed runtime is inlined once, each chart is a
precompiled Vega spec in one JSON block, and a Content-Security-Policy (`default-src 'none'`)
forbids the page any network request. Charts render as SVG with a small tooltip handler.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field
from typing import Any

import polars as pl

from ..display import format_value
from .items import ChartItem, Section, TableItem, TextItem
from .render import json_for_script, to_vega, vega_runtime

CSP = ("default-src 'none'; script-src 'unsafe-inline' 'unsafe-eval'; style-src 'unsafe-inline'; "
       "img-src data:; font-src 'none'; connect-src 'none'")

STYLE = """
body{font-family:system-ui,-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;margin:0;color:#222;background:#fafafa}
header{background:#1f3b57;color:#fff;padding:18px 28px}
header h1{margin:0 0 6px;font-size:22px}
header dl{display:grid;grid-template-columns:max-content auto;gap:2px 14px;margin:8px 0 0;font-size:13px}
header dt{opacity:.75}header dd{margin:0}
nav{padding:8px 28px;background:#e8eef4;font-size:14px}nav a{margin-right:14px;color:#1f3b57}
main{padding:0 28px 40px}
section{margin-top:22px}section>h2{border-bottom:2px solid #1f3b57;padding-bottom:4px}
p.intro{max-width:60em;color:#444}
.grid{display:flex;flex-wrap:wrap;gap:18px}
figure.chart{margin:0;background:#fff;border:1px solid #ddd;border-radius:4px;padding:10px;overflow-x:auto}
figure.chart figcaption{font-size:12px;color:#666;margin-top:4px}
.tablebox{background:#fff;border:1px solid #ddd;border-radius:4px;padding:10px;overflow-x:auto;margin:10px 0}
.tablebox h3{font-size:14px;margin:0 0 6px}
table.data{border-collapse:collapse;font-size:12px;font-variant-numeric:tabular-nums}
table.data th,table.data td{border-bottom:1px solid #eee;padding:3px 8px;text-align:right}
table.data th:first-child,table.data td:first-child,table.data td.t{text-align:left}
table.data thead th{background:#f0f3f6;position:sticky;top:0}
.vtip{position:fixed;display:none;pointer-events:none;background:rgba(255,255,255,.97);border:1px solid #999;
 border-radius:3px;padding:4px 6px;font-size:12px;z-index:10;box-shadow:0 2px 6px rgba(0,0,0,.2)}
.vtip th{text-align:right;color:#555;padding-right:6px;font-weight:normal}.vtip td{font-weight:bold}
p.note{font-size:12px;color:#555;max-width:70em}
.findings{background:#fff;border:1px solid #ddd;border-left:4px solid #1f3b57;border-radius:4px;padding:10px 16px;
 flex:1 1 100%;max-width:70em}
.findings h3{font-size:15px;margin:0 0 6px}.findings ul{margin:0;padding-left:18px}
.findings li{margin:4px 0;font-size:14px;line-height:1.4}
footer{padding:10px 28px;font-size:12px;color:#666}
"""

# Renders every chart spec, installs the tooltip handler, and marks the body when all are done
# (data-charts="done", or "error" with the failures on the console).
BOOT = r"""
(function () {
  var specs = JSON.parse(document.getElementById('vega-specs').textContent);
  var tip = document.createElement('div'); tip.className = 'vtip'; document.body.appendChild(tip);
  function esc(s) { return String(s).replace(/[&<>"]/g, function (c) {
    return {'&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;'}[c]; }); }
  function show(v) { return (typeof v === 'number' && !Number.isInteger(v)) ? v.toPrecision(4) : v; }
  function tooltip(handler, event, item, value) {
    if (value == null || value === '') { tip.style.display = 'none'; return; }
    var body = (typeof value === 'object')
      ? '<table>' + Object.keys(value).map(function (k) {
          return '<tr><th>' + esc(k) + '</th><td>' + esc(show(value[k])) + '</td></tr>'; }).join('') + '</table>'
      : esc(show(value));
    tip.innerHTML = body; tip.style.display = 'block';
    var x = event.clientX + 14, y = event.clientY + 14, w = tip.offsetWidth, h = tip.offsetHeight;
    if (x + w > window.innerWidth) { x = event.clientX - w - 10; }
    if (y + h > window.innerHeight) { y = event.clientY - h - 10; }
    tip.style.left = x + 'px'; tip.style.top = y + 'px';
  }
  var failures = 0;
  var jobs = Object.keys(specs).map(function (id) {
    var el = document.querySelector('#' + id + ' .vega');
    return vegaEmbed(el, specs[id], {mode: 'vega', renderer: 'svg', actions: false, tooltip: tooltip})
      .then(function () { el.setAttribute('data-rendered', 'yes'); })
      .catch(function (e) { failures++; console.error('chart ' + id + ': ' + e); });
  });
  Promise.all(jobs).then(function () { document.body.setAttribute('data-charts', failures ? 'error' : 'done'); });
})();
"""


@dataclass
class Provenance:
    """What the header states: where the results came from and how they were made."""

    version: str
    lake: str
    generated: str
    datasets: list[dict[str, Any]]  # dataset, n_queries, n_refs, source, gt (how the GT was built), techniques
    parameters: dict[str, str] = field(default_factory=dict)


def _cell(value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "&ndash;"
    return html.escape(format_value(value, separator=", "))


def table_html(item: TableItem) -> str:
    frame: pl.DataFrame = item.frame
    head = "".join(f"<th>{html.escape(c)}</th>" for c in frame.columns)
    text = [not (dtype.is_numeric() or dtype == pl.Boolean) for dtype in frame.dtypes]
    body = "".join("<tr>" + "".join(f"<td class='t'>{_cell(v)}</td>" if is_text else f"<td>{_cell(v)}</td>"
                                    for v, is_text in zip(row, text, strict=True)) + "</tr>"
                   for row in frame.iter_rows())
    note = f"<p class='note'>{html.escape(item.note)}</p>" if item.note else ""
    return (f"<div class='tablebox' id='{item.name}'><h3>{html.escape(item.title)}</h3>"
            f"<table class='data'><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>{note}</div>")


def text_html(item: TextItem) -> str:
    """A text item: its heading and one list entry per sentence (with its data-* attributes)."""
    entries = "".join(
        "<li" + "".join(f" data-{html.escape(k)}='{html.escape(v, quote=True)}'" for k, v in line.attrs.items())
        + f">{html.escape(line.text)}</li>" for line in item.lines)
    note = f"<p class='note'>{html.escape(item.note)}</p>" if item.note else ""
    return (f"<div class='findings' id='{item.name}-{'-'.join(item.datasets)}' data-name='{item.name}'>"
            f"<h3>{html.escape(item.title)}</h3><ul>{entries}</ul>{note}</div>")


def _header(prov: Provenance, title: str) -> str:
    rows = [("package", f"vpr_analytics {prov.version}"), ("lake", prov.lake), ("generated", prov.generated)]
    for i, d in enumerate(prov.datasets):
        rows.append(("datasets" if i == 0 else "",
                     f"{d['dataset']}: {d.get('n_queries', '?')} queries x {d.get('n_refs', '?')} refs "
                     f"({d.get('source', '')}); GT: {d.get('gt', '?')}; techniques: {', '.join(d.get('techniques', []))}"))
    rows += list(prov.parameters.items())
    cells = "".join(f"<dt>{html.escape(k)}</dt><dd>{html.escape(str(v))}</dd>" for k, v in rows)
    return f"<header><h1>{html.escape(title)}</h1><dl>{cells}</dl></header>"


def render_page(sections: list[Section], prov: Provenance, *, title: str = "VPR ensemble report") -> str:
    """The whole report: header, table of contents, sections, then the inline runtime and specs."""
    specs: dict[str, Any] = {}
    parts: list[str] = []
    for section in sections:
        blocks: list[str] = []
        for item in section.items:
            if isinstance(item, ChartItem):
                cid = f"chart-{len(specs) + 1}"
                specs[cid] = to_vega(item.chart)
                label = item.name + (f" ({', '.join(item.datasets)})" if item.datasets else "")
                blocks.append(f"<figure class='chart' id='{cid}' data-name='{html.escape(item.name)}'>"
                              f"<div class='vega'></div><figcaption>{html.escape(label)}</figcaption></figure>")
            elif isinstance(item, TextItem):
                blocks.append(text_html(item))
            else:
                blocks.append(table_html(item))
        parts.append(f"<section id='{section.id}'><h2>{html.escape(section.title)}</h2>"
                     f"<p class='intro'>{html.escape(section.intro)}</p><div class='grid'>{''.join(blocks)}</div></section>")
    nav = "".join(f"<a href='#{s.id}'>{html.escape(s.title)}</a>" for s in sections)
    return (
        "<!doctype html><html lang='en'><head><meta charset='utf-8'>"
        f"<meta http-equiv='Content-Security-Policy' content=\"{CSP}\">"
        "<meta name='viewport' content='width=device-width, initial-scale=1'>"
        f"<title>{html.escape(title)}</title><style>{STYLE}</style></head><body>"
        f"{_header(prov, title)}<nav>{nav}</nav><main>{''.join(parts)}</main>"
        f"<footer>Charts: Vega (inlined, offline). Datasets: cite the original authors (see each dataset's ReadMe).</footer>"
        f"<script type='application/json' id='vega-specs'>{json_for_script(specs)}</script>"
        f"<script>{vega_runtime()}</script><script>{BOOT}</script></body></html>"
    )


def single_chart_page(chart: Any, title: str) -> str:
    """One chart as an offline HTML page (what `vpr chart NAME --out FILE.html` writes)."""
    from datetime import UTC, datetime

    from .. import __version__

    section = Section("chart", title, "", [ChartItem(title, [], chart)])
    prov = Provenance(version=__version__, lake="", generated=datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S UTC"),
                      datasets=[])
    return render_page([section], prov, title=title)
