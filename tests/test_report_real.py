"""The report of the real Corridor and SPEDTEST data (../shared): every section present, the
numbers shown are the analyses' own, the file stays small; `vpr pipeline` on a VPR-Bench tree."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import polars as pl
import pytest
from click.testing import CliRunner
from polars.testing import assert_frame_equal

from tests.conftest import VPRBENCH, require_shared
from vpr_analytics.analytics import metrics
from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.lake import Lake, tables_with_dataset
from vpr_analytics.pipeline import run_analyses
from vpr_analytics.report.build import build_sections, write_report
from vpr_analytics.report.data import ReportData
from vpr_analytics.report.items import TableItem
from vpr_analytics.runs.pairs import run_bounds
from vpr_analytics.schema import schema

DATASETS = ["corridor", "spedtest"]


def analysed_copy(real_lake: Lake, target: Path) -> Lake:
    """A copy of the session's real lake (left untouched for other tests) with every analysis run."""
    shutil.copytree(real_lake.root, target, ignore=shutil.ignore_patterns(".lock"))
    copy = Lake(target)
    with copy.transaction() as tx:  # other tests may have stored results in the shared lake: start clean
        for table in tables_with_dataset():
            if schema(table).kind == "result":
                for ds in DATASETS:
                    tx.replace(table, dataset=ds)
    for ds in DATASETS:
        run_analyses(target, ds)
    with Engine(target) as engine:  # the one analysis over both datasets: the bounds of C_BA
        run_bounds(engine, copy, DATASETS)
    return Lake(target)


@pytest.fixture(scope="module")
def real_analysed(real_lake: Lake, tmp_path_factory) -> Lake:
    return analysed_copy(real_lake, tmp_path_factory.mktemp("real-report") / "lake")


@pytest.mark.slow
def test_real_report_has_every_section_and_stays_small(real_analysed: Lake, tmp_path: Path) -> None:
    out = tmp_path / "report.html"
    with Engine(real_analysed.root) as engine:
        result = write_report(engine, real_analysed, DATASETS, out)
    assert result.sections == ["findings", "techniques", "protocol", "complementarity", "switchhit", "confidence",
                               "switchfuse", "voting"]
    # 2 intervals + 2 PR + 2 tolerance sweeps (both GTs are "same index +- n": Corridor +-2, SPEDTEST +-0)
    # + 2 heat maps + bars + radar + 2 oracle + 2 x 4 SwitchHit + 2 x 2 confidence (AUC-PR heat map, reliability)
    # + 2 x 3 SwitchFuse + radar + 2 x 2 voting + 2 recommendation per-fold charts
    assert result.n_charts == 2 + 2 + 2 + 2 + 1 + 1 + 2 + 8 + 4 + 6 + 1 + 4 + 2
    assert result.n_bytes < 3_000_000


@pytest.mark.slow
def test_real_report_shows_the_analyses_numbers(real_analysed: Lake) -> None:
    with Engine(real_analysed.root) as engine:
        sections = build_sections(ReportData(engine, real_analysed, ["corridor"]))
        items = {i.name: i for s in sections for i in s.items}
        table = items["metrics-table"]
        assert isinstance(table, TableItem)
        expected = metrics.technique_metrics(engine, "corridor")
        assert_frame_equal(table.frame, expected, check_dtypes=False)  # the stored table = the library's
        assert table.frame.height == 10
        heat = items["complementarity-heatmap"].chart.to_dict()  # type: ignore[union-attr]
        rows = next(iter(heat["datasets"].values()))
        pairs = engine.query("SELECT \"primary\", secondary, complementarity FROM complementarity_pairs "
                             "WHERE dataset = 'corridor'")
        stored = {(r["primary"], r["secondary"]): r["complementarity"] for r in pairs.to_dicts()}
        assert len(rows) == 90
        for row in rows:  # shown rounded to 5 significant digits
            assert row["complementarity"] == pytest.approx(stored[(row["primary"], row["secondary"])], rel=1e-4)


@pytest.mark.slow
def test_pipeline_on_a_vprbench_tree(tmp_path: Path) -> None:
    require_shared(VPRBENCH)
    lake, out = tmp_path / "lake", tmp_path / "reports" / "corridor.html"
    r = CliRunner().invoke(cli, ["--lake", str(lake), "pipeline", "--dataset", "corridor", "--data-dir", str(VPRBENCH),
                                 "--out", str(out)])
    assert r.exit_code == 0, r.output
    text = out.read_text()
    assert "pipeline: vote done" in r.output and "pipeline: switchfuse done" in r.output
    names = json.loads(text.split("id='vega-specs'>")[1].split("</script>")[0]).keys()
    # intervals, PR, tolerance sweep (Corridor's GT is exactly +-2 frames), heat map, oracle, 4 SwitchHit,
    # 3 SwitchFuse, voting radar, McNemar, PR (no bars: one dataset), confidence AUC-PR heat map and reliability,
    # the recommendation's per-fold chart
    assert len(names) == 18
    assert "R@1 against tolerance on corridor" in text
    assert "pipeline: fuse done" in r.output
    summary = pl.read_parquet(next((lake / "switchhit_runs").rglob("*.parquet")))
    assert summary["techniques"][0].to_list() == ["netvlad", "amosnet", "cohog"]  # the thesis combination
