"""Report: chart builders give valid Vega-Lite specs with titles, axis titles and tooltips;
sections appear only when their inputs exist; display-side thinning and radar geometry;
the CLI (`vpr report`, `vpr chart`, `vpr pipeline`) on small synthetic lakes."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pytest
from click.testing import CliRunner

from tests.conftest import build_lake
from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError
from vpr_analytics.ingest.positions import Positions, positions_table
from vpr_analytics.lake import Lake
from vpr_analytics.pipeline import run_analyses
from vpr_analytics.report import charts, marks, radar
from vpr_analytics.report.build import build_chart, build_sections, chart_names, registry, write_report
from vpr_analytics.report.data import ReportData
from vpr_analytics.report.render import to_vega
from vpr_analytics.runs.pairs import run_bounds
from vpr_analytics.runs.sequence import run_seqmatch
from vpr_analytics.settings import SeqMatchSettings

# the eight thesis techniques, so the default SwitchFuse units resolve on the synthetic data
TECHS = ["alexnet_vpr", "amosnet", "calc", "cohog", "hog", "hybridnet", "netvlad", "regionvlad"]


def synthetic(rng: np.random.Generator, q: int, techniques: list[str]) -> dict[str, np.ndarray]:
    """Q x Q similarity matrices with a diagonal signal of varying strength (some queries wrong)."""
    out = {}
    for i, t in enumerate(techniques):
        m = rng.random((q, q)).astype(np.float32)
        m[np.arange(q), np.arange(q)] += 0.3 + 0.1 * i
        out[t] = m
    return out


@pytest.fixture(scope="module")
def analysed(tmp_path_factory) -> Lake:
    """Two datasets of 8 techniques with every analysis run by the pipeline's steps."""
    rng = np.random.default_rng(7)
    root = tmp_path_factory.mktemp("report") / "lake"
    for ds, q in (("alpha", 40), ("beta", 32)):
        build_lake(root, ds, synthetic(rng, q, TECHS), [[i] for i in range(q)])
        # positions 10 m apart along a line, so the pipeline's radius sweep runs too (the GT, "same
        # index", is frame-aligned: the tolerance sweep runs as well)
        line = Positions("query", np.arange(q) * 10.0, np.zeros(q), None, "test")
        with Lake(root).transaction() as tx:
            tx.write("positions", positions_table(ds, line, Positions("ref", line.x, line.y, None, "test")))
        # sequence techniques first (docs/methods.md §13; `vpr pipeline` does not make them), so the
        # analyses include them and the Sequences section has its inputs
        with Engine(root) as engine:
            run_seqmatch(engine, Lake(root), ds, [TECHS[0]], SeqMatchSettings(length="3,5"), progress=False)
        skipped = run_analyses(root, ds)
        assert skipped == [], skipped
    with Engine(root) as engine:  # the one analysis over both datasets: the bounds of C_BA
        run_bounds(engine, Lake(root), ["alpha", "beta"])
    return Lake(root)


def units(spec: dict[str, Any]) -> list[dict[str, Any]]:
    """Every unit spec (one with a mark) of a Vega-Lite spec, through layer/facet/concat."""
    found = []
    if "mark" in spec:
        found.append(spec)
    for key in ("layer", "hconcat", "vconcat", "concat"):
        for sub in spec.get(key, []):
            found += units(sub)
    if "spec" in spec:
        found += units(spec["spec"])
    return found


def check_spec(chart: Any) -> dict[str, Any]:
    """The chart's spec after checking: validates (to_dict), compiles to Vega, has a title,
    every shown x/y axis has a title, and some mark has a tooltip."""
    spec = chart.to_dict()  # altair validates against the Vega-Lite schema here
    assert to_vega(chart)["$schema"].startswith("https://vega.github.io/schema/vega/")
    title = spec.get("title")
    assert title and (title if isinstance(title, str) else title["text"])
    marks_ = units(spec)
    assert marks_
    for unit in marks_:
        enc = unit.get("encoding", {})
        for channel in ("x", "y"):
            if channel in enc and isinstance(enc[channel], dict) and "field" in enc[channel]:
                assert enc[channel].get("title"), (channel, enc[channel])
    assert any("tooltip" in u.get("encoding", {}) for u in marks_)
    return spec


def test_every_registered_chart_builds_a_valid_spec(analysed: Lake) -> None:
    with Engine(analysed.root) as engine:
        for name in chart_names():
            entry = registry()[name]
            data = ReportData(engine, analysed, ["alpha"] if entry.per_dataset else ["alpha", "beta"])
            spec = check_spec(build_chart(data, name))
            assert json.dumps(spec)  # serialisable: no NaN or numpy scalars left


def test_sections_follow_the_inputs(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    lake = build_lake(tmp_path / "lake", "alpha", synthetic(rng, 20, ["hog", "cohog", "netvlad"]),
                      [[i] for i in range(20)])

    def sections() -> list[str]:
        with Engine(lake.root) as engine:
            return [s.id for s in build_sections(ReportData(engine, lake, ["alpha"]))]

    # only outcomes, no result table yet: nothing to show (the report reads only stored results)
    assert sections() == []
    runner = CliRunner()
    assert runner.invoke(cli, ["--lake", str(lake.root), "metrics", "--dataset", "alpha"]).exit_code == 0
    assert sections() == ["techniques"]
    assert runner.invoke(cli, ["--lake", str(lake.root), "leaderboard", "--dataset", "alpha"]).exit_code == 0
    assert sections() == ["findings", "techniques"]
    assert runner.invoke(cli, ["--lake", str(lake.root), "complementarity", "--dataset", "alpha"]).exit_code == 0
    assert sections() == ["findings", "techniques", "complementarity"]
    result = runner.invoke(cli, ["--lake", str(lake.root), "switchhit", "--dataset", "alpha",
                                 "--techniques", "netvlad,hog,cohog"])
    assert result.exit_code == 0, result.output
    assert sections() == ["findings", "techniques", "complementarity", "switchhit"]
    assert runner.invoke(cli, ["--lake", str(lake.root), "vote", "--dataset", "alpha"]).exit_code == 0
    assert sections() == ["findings", "techniques", "complementarity", "switchhit", "voting"]


def test_report_of_everything(analysed: Lake, tmp_path: Path) -> None:
    out = tmp_path / "r.html"
    with Engine(analysed.root) as engine:
        result = write_report(engine, analysed, ["alpha", "beta"], out)
    assert result.sections == ["findings", "techniques", "protocol", "complementarity", "switchhit", "confidence",
                              "switchfuse", "voting", "sequences"]
    text = out.read_text()
    assert text.index("<section id='findings'") < text.index("<section id='techniques'")
    specs = json.loads(text.split("<script type='application/json' id='vega-specs'>")[1].split("</script>")[0])
    assert len(specs) == result.n_charts == text.count("<figure class='chart'")
    # offline: the only URLs are Vega's schema ids and XML namespaces inside the inlined code
    assert "<script src" not in text and "<link" not in text and "@import" not in text
    assert "default-src 'none'" in text
    # provenance header
    assert "vpr_analytics" in text and str(analysed.root.resolve()) in text and "alpha: 40 queries" in text


def test_report_restricted_to_techniques(analysed: Lake, tmp_path: Path) -> None:
    with Engine(analysed.root) as engine:
        data = ReportData(engine, analysed, ["alpha"], ["hog", "cohog"])
        sections = build_sections(data)
    table = next(i for s in sections for i in s.items if getattr(i, "name", "") == "metrics-table")
    assert table.frame["technique"].to_list() == ["cohog", "hog"]
    heat = next(i for s in sections for i in s.items if i.name == "complementarity-heatmap")
    values = heat.chart.to_dict()["datasets"]
    names = {row["primary"] for rows in values.values() for row in rows}
    assert names == {"cohog", "hog"}


def test_empty_lake_is_a_clear_error(tmp_path: Path) -> None:
    runner = CliRunner()
    result = runner.invoke(cli, ["--lake", str(tmp_path / "nothing"), "report", "--dataset", "x",
                                 "--out", str(tmp_path / "r.html")])
    assert result.exit_code == 1
    assert "holds no dataset" in str(result.exception) or "holds no dataset" in result.output
    with pytest.raises(VprError, match="holds no dataset"):
        write_report(Engine(tmp_path), Lake(tmp_path), ["x"], tmp_path / "r.html")


def test_unknown_dataset_and_chart(analysed: Lake, tmp_path: Path) -> None:
    runner = CliRunner()
    base = ["--lake", str(analysed.root)]
    r = runner.invoke(cli, [*base, "report", "--dataset", "gamma", "--out", str(tmp_path / "r.html")])
    assert r.exit_code == 1 and "gamma" in str(r.exception)
    r = runner.invoke(cli, [*base, "chart", "no-such-chart", "--dataset", "alpha", "--out", str(tmp_path / "c.svg")])
    assert r.exit_code == 1 and "vpr chart --list" in str(r.exception)
    r = runner.invoke(cli, [*base, "chart", "pr-curves", "--dataset", "alpha", "--out", str(tmp_path / "c.pdf")])
    assert r.exit_code == 1 and ".svg" in str(r.exception)


def test_chart_without_inputs_says_what_it_needs(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    lake = build_lake(tmp_path / "lake", "alpha", synthetic(rng, 12, ["hog", "cohog"]), [[i] for i in range(12)])
    with Engine(lake.root) as engine, pytest.raises(VprError, match="switchhit_decisions"):
        build_chart(ReportData(engine, lake, ["alpha"]), "switch-pattern")


@pytest.mark.parametrize("suffix", ["svg", "png", "html"])
def test_vpr_chart_exports(analysed: Lake, tmp_path: Path, suffix: str) -> None:
    out = tmp_path / f"heat.{suffix}"
    r = CliRunner().invoke(cli, ["--lake", str(analysed.root), "chart", "complementarity-heatmap",
                                 "--dataset", "alpha", "--out", str(out)])
    assert r.exit_code == 0, r.output
    body = out.read_bytes()
    if suffix == "svg":
        assert body.startswith(b"<svg") and b"C_BA on alpha" in body
    elif suffix == "png":
        assert body[:8] == b"\x89PNG\r\n\x1a\n"
    else:
        assert b"vegaEmbed" in body and b"C_BA on alpha" in body and b"<script src" not in body


def test_chart_list() -> None:
    r = CliRunner().invoke(cli, ["chart", "--list"])
    assert r.exit_code == 0
    for name in ("pr-curves", "complementarity-heatmap", "bounds-radar", "switch-pattern", "voting-radar",
                 "voting-mcnemar", "rescue-counts"):
        assert name in r.output


def test_thin_curves_keeps_ends_and_caps_points() -> None:
    # 2 systems x 1000 points, cap 200 per curve: 200 each, first and last kept
    n = 1000
    frame = pl.DataFrame({"system": ["a"] * n + ["b"] * n, "recall": list(np.linspace(0, 1, n)) * 2,
                          "precision": list(np.linspace(1, 0.5, n)) * 2})
    thinned, note = marks.thin_curves(frame, "system", ["recall"], per_curve=200)
    assert thinned.group_by("system").len().sort("system")["len"].to_list() == [200, 200]
    for part in thinned.partition_by("system"):
        assert part["recall"][0] == 0.0 and part["recall"][-1] == 1.0
    assert note is not None and "2,000 curve points thinned to 400" in note
    same, none = marks.thin_curves(frame.head(50), "system", ["recall"], per_curve=200)
    assert same.height == 50 and none is None


def test_query_blocks() -> None:
    assert marks.query_blocks(3576, 5000) == 1  # one tick per query fits
    assert marks.query_blocks(3576, 5000, n_series=3) == 3  # ceil(10728 / 5000) = 3
    assert marks.query_blocks(20000, 5000) == 4


def test_radar_geometry_places_values_on_spokes() -> None:
    # 4 axes clockwise from the top: a at (0, r), b at (r, 0), c at (0, -r), d at (-r, 0)
    frame = pl.DataFrame({"p": ["x"] * 4, "axis": ["a", "b", "c", "d"], "s": ["m"] * 4, "v": [1.0, 0.5, 0.0, 2.0]})
    geo = radar.radar_geometry(frame, panel="p", axis="axis", series="s", value="v", max_value=2.0)
    series = geo.filter(pl.col("kind") == "series").sort("order")
    pts = [(round(x, 9), round(y, 9)) for x, y in zip(series["x"], series["y"], strict=True)]
    # radius = v / 2: a 0.5 up, b 0.25 right, c at the centre, d 1.0 left; the polygon closes on a
    assert pts == [(0.0, 0.5), (0.25, 0.0), (0.0, 0.0), (-1.0, 0.0), (0.0, 0.5)]
    rings = geo.filter(pl.col("kind") == "ring")
    assert rings["path"].n_unique() == len(radar.RINGS) and rings["value"].max() == 2.0
    assert geo.filter(pl.col("kind") == "label")["axis"].to_list() == ["a", "b", "c", "d"]
    nan = frame.with_columns(pl.Series("v", [math.nan, 1.0, 1.0, 1.0]))
    geo = radar.radar_geometry(nan, panel="p", axis="axis", series="s", value="v", max_value=1.0)
    first = geo.filter(pl.col("kind") == "series").sort("order").row(0, named=True)
    assert (first["x"], first["y"]) == (0.0, 0.0)  # an undefined value sits at the centre


def test_builders_on_tiny_frames() -> None:
    summary = pl.DataFrame({"system": ["a", "switchhit"], "n_correct": [3, 4], "accuracy": [0.3, 0.4],
                            "share_chosen": [1.0, 1.0]})
    check_spec(charts.correct_counts(summary, "t", highlight=["switchhit"]))
    check_spec(charts.share_chosen(summary, "t"))
    pairs = pl.DataFrame({"first": ["a", "b"], "second": ["b", "a"], "z": [1.5, -1.5]})
    spec = check_spec(charts.heatmap(pairs, row="first", col="second", value="z", title="Z", row_title="First",
                                     col_title="Second", value_title="Z", diverging=True))
    assert spec["layer"][0]["encoding"]["color"]["scale"]["domainMid"] == 0
    decisions = pl.DataFrame({"query_id": list(range(6)), "chosen": ["a", "b"] * 3, "correct": [True, False] * 3,
                              "n_switches": [0, 1] * 3})
    check_spec(charts.correct_strip(decisions, x="query_id", x_title="Query id", y="chosen", y_title="Chosen",
                                    title="pattern"))
    check_spec(charts.rescue_counts(pl.DataFrame({"kind": ["rescued", "lost"], "n_queries": [2, 1]}), "rescue"))


def test_nordland_sized_pattern_is_aggregated_and_says_so() -> None:
    from vpr_analytics.report.sections.switchhit import Run, pattern

    n = 12000
    decisions = pl.DataFrame({"query_id": list(range(n)), "chosen": ["a", "b", "c"] * (n // 3),
                              "correct": [True, False] * (n // 2), "n_switches": [0] * n})
    run = Run("big", "r", ["a", "b", "c"], {"threshold": 0.5}, decisions)

    class Data:
        selected = None

    import vpr_analytics.report.sections.switchhit as sh

    original = sh.runs
    sh.runs = lambda data, ds: [run]  # type: ignore[assignment]
    try:
        (chart,) = pattern(Data(), ["big"])  # type: ignore[arg-type]
    finally:
        sh.runs = original
    spec = check_spec(chart)
    rows = next(iter(spec["datasets"].values()))
    assert len(rows) <= marks.MAX_MARKS
    # ceil(12000 queries x 3 techniques / 5000) = 8 queries per block: 1500 blocks x 3 = 4500 rows
    assert "aggregated into blocks of 8" in " ".join(spec["title"]["subtitle"])


def test_pipeline_reuses_the_lake_and_reports(analysed: Lake, tmp_path: Path) -> None:
    out = tmp_path / "alpha.html"
    r = CliRunner().invoke(cli, ["--lake", str(analysed.root), "pipeline", "--dataset", "alpha",
                                 "--data-dir", str(tmp_path), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "reusing it" in r.output and out.stat().st_size > 100_000


def test_pipeline_unavailable_dataset_says_where_and_how(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """gardens is registered but not here; its download fails (no network: simulated)."""
    from vpr_analytics.datasets import fetch

    def offline(url: str, target: Path, **kw: Any) -> Path:
        raise VprError(f"cannot download {url}: network unreachable")

    monkeypatch.setattr(fetch, "download", offline)
    data_dir = tmp_path / "raw"
    r = CliRunner().invoke(cli, ["--lake", str(tmp_path / "lake"), "pipeline", "--dataset", "gardens",
                                 "--data-dir", str(data_dir), "--out", str(tmp_path / "g.html")])
    assert r.exit_code == 1
    message = str(r.exception)
    assert "gardens" in message and str(data_dir) in message  # where it looked
    assert "network unreachable" in message and "Download it by hand from https://" in message  # how to get it
    assert not (tmp_path / "g.html").exists()


def test_precision_axis_starts_at_the_lowest_precision_drawn() -> None:
    points = pl.DataFrame({"system": ["a"] * 3, "recall": [0.0, 0.5, 1.0], "precision": [1.0, 0.9, 0.83],
                           "threshold": [0.9, 0.5, 0.1]})
    assert charts.precision_floor(points) == pytest.approx(0.80)  # 0.83 rounded down to 0.05
    assert charts.precision_floor(points.with_columns(pl.lit(0.02).alias("precision"))) == 0.0
    spec = check_spec(charts.pr_curves(points, "PR"))
    assert spec["encoding"]["y"]["scale"]["domain"] == [pytest.approx(0.8), 1]
    assert "precision axis from 0.80" in spec["title"]["subtitle"]
    many = pl.concat([points.with_columns(pl.lit(f"s{i}").alias("system")) for i in range(15)])
    spec = check_spec(charts.pr_curves(many, "PR", dashed=["s0", "s1"]))
    assert spec["encoding"]["color"]["scale"]["scheme"] == "tableau20"  # 15 systems, 15 colours
    assert "strokeDash" in spec["encoding"]


def test_radar_centre_separates_close_counts() -> None:
    # 98 and 102 of 111: span 13, step 5, a quarter span is below one step, so the centre is
    # floor((98 - 5) / 5) * 5 = 90: radii (98 - 90) / 21 = 0.381 and (102 - 90) / 21 = 0.571
    assert radar.radial_floor(98, 111) == 90
    assert radar.radial_floor(505, 607) == 470  # span 102: a quarter 25.5 -> floor(479.5 / 10) * 10
    assert radar.radial_floor(3, 111) == 0
    frame = pl.DataFrame({"p": ["x"] * 3, "axis": ["a", "b", "c"], "s": ["m"] * 3, "v": [98.0, 102.0, 111.0]})
    geo = radar.radar_geometry(frame, panel="p", axis="axis", series="s", value="v", max_value=111, min_value=90)
    series = geo.filter(pl.col("kind") == "series").sort("order")
    radii = [math.hypot(x, y) for x, y in zip(series["x"], series["y"], strict=True)][:3]
    assert radii == pytest.approx([8 / 21, 12 / 21, 1.0])
    labels = geo.filter(pl.col("kind") == "ringlabel")["value"].to_list()
    assert labels == pytest.approx([90 + 21 * r for r in radar.RINGS])


def test_bars_across_datasets_need_two_datasets(analysed: Lake) -> None:
    from vpr_analytics.report.sections.complementarity import bars_across_datasets

    with Engine(analysed.root) as engine:
        assert bars_across_datasets(ReportData(engine, analysed, ["alpha"]), ["alpha"]) is None
        assert bars_across_datasets(ReportData(engine, analysed, ["alpha", "beta"]), ["alpha", "beta"]) is not None


def test_findings_lead_the_report(analysed: Lake) -> None:
    from vpr_analytics.analytics.leaderboard import leaderboard
    from vpr_analytics.report.items import TextItem

    with Engine(analysed.root) as engine:
        sections = build_sections(ReportData(engine, analysed, ["alpha"]))
        board = leaderboard(engine, "alpha")
        stored = engine.query("SELECT pick FROM recommendations WHERE dataset = 'alpha' AND train_dataset = 'alpha'")
    assert sections[0].id == "findings"
    names = [i.name for i in sections[0].items]
    assert names == ["recommendation-summary", "recommendation-folds", "recommendation-table",
                     "findings-summary", "findings-intervals", "leaderboard-table"]
    recommended = sections[0].items[0]  # the recommendation opens the findings, from the stored table
    assert isinstance(recommended, TextItem) and recommended.lines[0].attrs["system"] == stored["pick"].item()
    assert recommended.lines[0].text.startswith(f"Deploy {stored['pick'].item()} ")
    del sections[0].items[:3]
    text = sections[0].items[0]
    assert isinstance(text, TextItem)
    assert text.lines[0].attrs == {"family": "technique", "system": board["reference"][0], "verdict": "reference"}
    assert {line.attrs.get("family") for line in text.lines[1:-1]} == {"switchhit", "switchfuse", "selection", "fusion",
                                                                        "voting"}
    spec = check_spec(sections[0].items[1].chart)  # type: ignore[union-attr]
    rows = max(spec["datasets"].values(), key=len)  # the systems (the other data: the reference's rule)
    assert len(rows) == board.height and sum(r["is_reference"] for r in rows) == 1
    table = sections[0].items[2]
    assert table.frame.height == board.height  # type: ignore[union-attr]
