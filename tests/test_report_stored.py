"""The report reads only stored results, and the pipeline stores what the commands store.

- Every analysis run (by the pipeline's library calls), then every function of
  vpr_analytics.analytics and the engine's named statistics made to raise: the report of
  both datasets still builds, every section present, with nothing left to note.
- The report's modules import nothing callable from vpr_analytics.analytics (constants only).
- What the report shows equals what the commands print (metrics, SwitchHit's comparison).
- `vpr pipeline`'s analyses (library calls) leave the same result tables as the `vpr`
  commands run by hand.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import io
import pkgutil
import shutil
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

import vpr_analytics.analytics
from tests.analysis_commands import TECHNIQUES, build_analysis_lake
from vpr_analytics.analytics.protocol import DEFAULT_VALUES
from vpr_analytics.cli.main import main
from vpr_analytics.engine import Engine
from vpr_analytics.lake import Lake
from vpr_analytics.pipeline import ORACLE_SIZES, THESIS_COMBINATION, run_analyses
from vpr_analytics.report.build import build_sections, write_report
from vpr_analytics.report.data import ReportData
from vpr_analytics.runs.metrics import run_metrics
from vpr_analytics.runs.pairs import run_bounds
from vpr_analytics.runs.switching import run_switchhit
from vpr_analytics.schema import all_schemas
from vpr_analytics.settings.analyses import SELECT_MODES

REPORT = Path(vpr_analytics.__file__).parent / "report"
DATASETS = ("alpha", "beta")


@pytest.fixture(scope="module")
def analysed(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("stored") / "lake"
    build_analysis_lake(root, n_queries=40, n_refs=50)
    for ds in DATASETS:
        assert run_analyses(root, ds) == []
    with Engine(root) as engine:
        run_bounds(engine, Lake(root), list(DATASETS))
    return root


def analytics_modules() -> list:
    return [importlib.import_module(f"vpr_analytics.analytics.{m.name}")
            for m in pkgutil.iter_modules(vpr_analytics.analytics.__path__)]


def test_the_report_calls_no_analysis(analysed: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    patched = []
    for module in analytics_modules():
        for name, value in vars(module).items():
            if inspect.isfunction(value) and value.__module__ == module.__name__:
                def refuse(*args, _name=f"{module.__name__}.{name}", **kwargs):  # noqa: ANN002, ANN003, ANN202
                    raise AssertionError(f"the report called {_name}")
                monkeypatch.setattr(module, name, refuse)
                patched.append(name)
    assert {"pr_curve_points", "mcnemar_pairs", "leaderboard", "bounds", "switchhit_comparison"} <= set(patched)

    def no_statistic(self, name, **params):  # noqa: ANN001, ANN003, ANN202
        raise AssertionError(f"the report ran the SQL statistic {name}")

    def no_view(self, name, data):  # noqa: ANN001, ANN202
        raise AssertionError(f"the report registered {name} (an analysis's input)")

    monkeypatch.setattr(Engine, "sql", no_statistic)
    monkeypatch.setattr(Engine, "register", no_view)
    with Engine(analysed) as engine:
        result = write_report(engine, Lake(analysed), list(DATASETS), tmp_path / "r.html")
    assert result.sections == ["findings", "techniques", "protocol", "complementarity", "switchhit", "confidence",
                               "switchfuse", "voting"]
    assert result.notes == []
    text = (tmp_path / "r.html").read_text()
    assert "Bounds of C_BA over alpha, beta" in text and "McNemar Z between voting schemes" in text


def test_the_report_imports_nothing_callable_from_the_analytics() -> None:
    wrong = []
    for path in sorted(REPORT.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                wrong += [f"{path.name}: import {a.name}" for a in node.names if ".analytics" in a.name]
            if not isinstance(node, ast.ImportFrom):
                continue
            module = node.module or ""
            if node.level:  # relative: every report module sits inside vpr_analytics
                module = "vpr_analytics." + module if module else "vpr_analytics"
            if module == "vpr_analytics":
                wrong += [f"{path.name}: {a.name}" for a in node.names if a.name == "analytics"]
            if not module.startswith("vpr_analytics.analytics"):
                continue
            imported = importlib.import_module(module)
            for alias in node.names:
                value = getattr(imported, alias.name)
                if callable(value) or inspect.ismodule(value):
                    wrong.append(f"{path.name}: {module}.{alias.name}")
    assert not wrong, f"the report imports from vpr_analytics.analytics more than constants: {wrong}"


def test_missing_and_stale_results_are_noted(analysed: Path, tmp_path: Path) -> None:
    root = tmp_path / "lake"
    shutil.copytree(analysed, root)
    code, _, err = _vpr(root, "switchhit", "-d", "alpha", "-t", "hog,calc")  # a run the leaderboard has not seen
    assert code == 0, err
    with Engine(root) as engine:
        data = ReportData(engine, Lake(root), ["alpha", "beta"])
        build_sections(data)
    assert any("the stored leaderboard is out of date: 1 system run(s) stored since" in n and
               "vpr leaderboard -d alpha" in n for n in data.notes), data.notes
    with Engine(root) as engine:
        data = ReportData(engine, Lake(root), ["alpha", "beta"], ["hog", "calc", "cohog"])
        build_sections(data)
    assert not any("bounds" in n for n in data.notes)  # bounds over the same datasets, filtered
    code, _, err = _vpr(root, "leaderboard", "-d", "alpha")
    assert code == 0, err
    with Engine(root) as engine:
        data = ReportData(engine, Lake(root), ["alpha"])
        build_sections(data)
    assert data.notes == []


def test_what_the_report_shows_is_what_the_commands_print(analysed: Path) -> None:
    lake = Lake(analysed)
    with Engine(analysed) as engine:
        data = ReportData(engine, lake, ["alpha"])
        sections = {s.id: s for s in build_sections(data)}
        metrics = next(i for i in sections["techniques"].items if i.name == "metrics-table")
        printed = run_metrics(engine, lake, "alpha", save=False).table
        assert metrics.frame.equals(printed)  # type: ignore[union-attr]
        table = next(i for i in sections["switchhit"].items if i.name == "switchhit-comparison")
        run = run_switchhit(engine, lake, "alpha", THESIS_COMBINATION, save=False, with_metrics=True)
        assert table.frame.equals(run.comparison)  # type: ignore[union-attr]
        assert table.note.startswith(run.verdict)  # type: ignore[union-attr]


def _vpr(root: Path, *args: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = 0
    with redirect_stdout(out), redirect_stderr(err):
        try:
            main(["--lake", str(root), *args])
        except SystemExit as exc:
            code = int(exc.code or 0)
    return code, out.getvalue(), err.getvalue()


def stored(root: Path) -> dict[str, list]:
    out = {}
    with Engine(root) as engine:
        for table in all_schemas().values():
            if table.kind == "result":
                cols = [f'"{c.name}"' for c in table.columns if c.type != "timestamp"]
                out[table.name] = engine.query(f'SELECT {", ".join(cols)} FROM "{table.name}" ORDER BY ALL').rows()
    return out


def test_the_pipeline_stores_what_the_commands_store(tmp_path: Path) -> None:
    by_library, by_hand = tmp_path / "library", tmp_path / "hand"
    for root in (by_library, by_hand):
        build_analysis_lake(root, n_queries=30, n_refs=40)
    assert run_analyses(by_library, "alpha") == []
    every = ",".join(sorted(TECHNIQUES))
    commands = [["metrics", "-d", "alpha"],
                ["metrics", "-d", "alpha", "--sweep", "tolerance=" + ",".join(f"{v:g}" for v in DEFAULT_VALUES["tolerance"])],
                ["complementarity", "-d", "alpha"], ["mcnemar", "-d", "alpha"],
                *[["oracle", "-d", "alpha", "--size", str(k), "--top", "1"] for k in ORACLE_SIZES],
                ["switchhit", "-d", "alpha", "-t", ",".join(THESIS_COMBINATION)], ["switchfuse", "-d", "alpha"],
                ["fuse", "-d", "alpha", "-t", every], ["vote", "-d", "alpha", "-t", every, "--scheme", "all"],
                ["confidence", "-d", "alpha"],
                *[["select", "-d", "alpha", "-t", ",".join(THESIS_COMBINATION), "--mode", m] for m in SELECT_MODES],
                ["recommend", "-d", "alpha"], ["leaderboard", "-d", "alpha"]]
    for argv in commands:
        code, _, err = _vpr(by_hand, *argv)
        assert code == 0, (argv, err)
    library, hand = stored(by_library), stored(by_hand)
    filled = {t for t, rows in library.items() if rows}
    assert filled == {t for t, rows in hand.items() if rows} and len(filled) >= 15, filled
    for table in library:
        assert library[table] == hand[table], f"result table {table} differs between the pipeline and the commands"
