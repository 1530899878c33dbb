"""One definition per setting: every setting's default, flag, help and checks are declared once, in
vpr_analytics/settings/; the CLI's options are generated from the declarations; nothing else
in the package restates a setting's default (an ast scan of every module)."""

from __future__ import annotations

import ast
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import click
import pytest

from tests.test_cli_options import COMMANDS
from vpr_analytics.cli.options import VprOption
from vpr_analytics.errors import VprError
from vpr_analytics.settings import (
    ALL,
    EvidenceSettings,
    EvidenceTableSettings,
    FoldSettings,
    MpfSettings,
    SwitchFuseSettings,
    SwitchHitSettings,
    VoteSettings,
)

PACKAGE = Path(__file__).resolve().parents[1] / "vpr_analytics"
SETTINGS_DIR = PACKAGE / "settings"
NAMES = {name for cls in ALL for name in cls.specs()}
# the same names for other things: a .mat element's file offset (`top`) and byte order (`order`)
UNRELATED = {"ingest/matlab.py": {"top", "order"}}
FLAGS = {spec.flag for cls in ALL for spec in cls.specs().values()}


def test_every_field_is_declared_and_its_default_is_valid() -> None:
    for cls in ALL:
        specs = cls.specs()  # raises for a field not made by setting() / like()
        assert specs, cls
        cls().validate()
        for name, spec in specs.items():
            assert spec.help and spec.flag.startswith("--"), (cls, name)


def test_shared_parts_are_one_declaration() -> None:
    """SwitchHit's settings are inside SwitchFuse's; the folds, fold order and seed are one set for
    SwitchHit, SwitchFuse, MPF, voting and the evidence table; the evidence settings one set too."""
    def same(part: type, whole: type, changed: set[str] = frozenset()) -> None:  # type: ignore[assignment]
        for name, spec in part.specs().items():
            assert name in whole.specs(), (part, whole, name)
            if name not in changed:
                assert whole.specs()[name] == spec and whole.field(name).default == part.field(name).default, name

    same(FoldSettings, SwitchHitSettings)
    same(EvidenceSettings, SwitchHitSettings)
    same(SwitchHitSettings, SwitchFuseSettings, {"order"})  # its flag is --unit-order
    same(FoldSettings, MpfSettings)
    same(MpfSettings, SwitchFuseSettings)
    same(FoldSettings, VoteSettings, {"folds"})  # its own help text, the same default
    same(FoldSettings, EvidenceTableSettings, {"folds"})  # optional: default none (the whole dataset)
    assert VoteSettings.field("folds").default == FoldSettings.field("folds").default
    assert EvidenceTableSettings.field("folds").default is None
    assert SwitchFuseSettings.specs()["order"].flag == "--unit-order"
    assert SwitchFuseSettings().switchhit() == SwitchHitSettings()


def test_validation_names_the_flag() -> None:
    for settings, message in ((SwitchHitSettings(threshold=1.5), "--threshold must be in [0, 1], got 1.5"),
                              (SwitchHitSettings(bins=0), "--bins must be at least 1, got 0"),
                              (SwitchHitSettings(alpha=-1.0), "--alpha must be a finite number >= 0, got -1.0"),
                              (SwitchHitSettings(likelihood="x"), "--likelihood must be one of bayes, thesis, got 'x'"),
                              (SwitchFuseSettings(order="x"), "--unit-order must be one of complementarity, sequential"),
                              (VoteSettings(folds=1), "--folds must be at least 2, got 1"),
                              (SwitchHitSettings(seed=True), "--seed must be a whole number")):
        with pytest.raises(VprError, match=message.replace("[", r"\[").replace("]", r"\]")):
            settings.validate()


def test_generated_options_carry_the_declared_defaults() -> None:
    declared: dict[tuple[str, str], set[object]] = {}
    for cls in ALL:
        for name, spec in cls.specs().items():
            declared.setdefault((spec.flag, spec.help), set()).add(json.dumps(cls.field(name).default, default=str))
    generated = 0
    for path, command in COMMANDS:
        for param in command.params:
            if isinstance(param, VprOption) and param.setting is not None:
                generated += 1
                key = (param.setting.flag, param.setting.help)
                assert key in declared, (path, param.opts)
                assert json.dumps(param.default, default=str) in declared[key], (path, param.opts, param.default)
                assert param.opts[0] == param.setting.flag
    assert generated > 50


def test_no_option_restates_a_setting() -> None:
    """Every option with a setting's flag is generated from a declaration (none written by hand)."""
    by_hand = [f"{' '.join(path)} {param.opts[0]}" for path, command in COMMANDS for param in command.params
               if isinstance(param, click.Option) and param.opts[0] in FLAGS and not getattr(param, "setting", None)]
    assert not by_hand, f"written by hand, but a setting declares the flag: {by_hand}"


def _literal(node: ast.expr | None) -> bool:
    """A default written as a value (a number, a string, True / False), not None or a reference."""
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        node = node.operand
    return isinstance(node, ast.Constant) and node.value is not None


def restated_defaults(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(), str(path))
    names = NAMES - UNRELATED.get(str(path.relative_to(PACKAGE)), set())
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            args = node.args
            positional = [*args.posonlyargs, *args.args]
            pairs = list(zip(positional[len(positional) - len(args.defaults):], args.defaults, strict=True))
            pairs += [(a, d) for a, d in zip(args.kwonlyargs, args.kw_defaults, strict=True) if d is not None]
            found += [f"{path.relative_to(PACKAGE)}:{node.lineno} {node.name}({a.arg}={ast.unparse(d)})"
                      for a, d in pairs if a.arg in names and _literal(d)]
        elif isinstance(node, ast.ClassDef):
            for stmt in node.body:
                if isinstance(stmt, ast.AnnAssign) and isinstance(stmt.target, ast.Name) \
                        and stmt.target.id in names and _literal(stmt.value):
                    found.append(f"{path.relative_to(PACKAGE)}:{stmt.lineno} {node.name}.{stmt.target.id}")
        elif isinstance(node, ast.Call):
            name = ast.unparse(node.func)
            if name in ("option", "click.option") and node.args and isinstance(node.args[0], ast.Constant) \
                    and str(node.args[0].value).split("/")[0] in FLAGS:
                found.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {name}({node.args[0].value!r}, ...)")
    return found


def test_no_default_is_restated_outside_the_settings() -> None:
    """No function parameter, dataclass field or hand-written option named after a setting has a
    default of its own: it reads the declaration (e.g. `seed: int = FoldSettings.seed`) or is None."""
    found = [hit for path in sorted(PACKAGE.rglob("*.py")) if SETTINGS_DIR not in path.parents
             for hit in restated_defaults(path)]
    assert not found, "defaults restated outside vpr_analytics/settings/:\n" + "\n".join(found)


def test_the_scan_finds_a_restated_default(tmp_path: Path) -> None:
    bad = PACKAGE / "_probe_settings_scan.py"
    try:
        bad.write_text("def f(folds: int = 4, *, seed=0, alpha=None):\n    pass\n\n\nclass C:\n    bins: int = 10\n\n"
                       "x = option('--threshold', default=0.5)\n")
        hits = restated_defaults(bad)
    finally:
        bad.unlink()
    assert [h.split(" ", 1)[1] for h in hits] == ["f(folds=4)", "f(seed=0)", "C.bins", "option('--threshold', ...)"]


def test_settings_import_nothing_heavy() -> None:
    """`vpr --help` imports the settings (options are generated from them): stdlib only."""
    code = ("import sys; import vpr_analytics.settings; "
            "print(','.join(sorted({m.split('.')[0] for m in sys.modules} & {'numpy', 'polars', 'click', 'duckdb', "
            "'scipy', 'altair', 'sklearn', 'pyarrow'})))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == ""


def test_a_settings_object_is_a_dataclass_with_the_run_ids_keys() -> None:
    """Stored run ids hash as_dict(): the keys are the settings' field names, as before."""
    keys = set(SwitchHitSettings().as_dict())
    assert keys == {"threshold", "folds", "fold_order", "seed", "bins", "likelihood", "alpha", "calibration",
                    "evidence", "ranking", "reference", "order"}
    assert dataclasses.is_dataclass(SwitchHitSettings)
