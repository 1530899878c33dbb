"""A fast CLI: light commands import no heavy library; lazy loading still lists every command."""

from __future__ import annotations

import importlib
import json
import pkgutil
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

import vpr_analytics.cli
from vpr_analytics.cli.main import LAZY_COMMANDS, cli, load_commands
from vpr_analytics.ingest.sample import ingest_sample
from vpr_analytics.lake import Lake

HEAVY = ("altair", "vl_convert", "scipy", "sklearn", "cv2", "skimage", "torch")

# runs `vpr ARGS...` in a fresh interpreter, then writes which heavy modules got imported
PROBE = """
import json, sys
heavy_names, out, args = set(sys.argv[1].split(",")), sys.argv[2], sys.argv[3:]
from vpr_analytics.cli.main import main
code = 0
try:
    main(args)
except SystemExit as exc:
    code = exc.code or 0
heavy = sorted({m.split('.')[0] for m in sys.modules} & heavy_names)
open(out, 'w').write(json.dumps({"code": code, "heavy": heavy}))
"""


@pytest.fixture(scope="module")
def sample_lake(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("sample") / "lake"
    ingest_sample(Lake(root), progress=False)
    return root


@pytest.mark.parametrize("args", [
    ["--version"],
    ["--help"],
    ["datasets"],
    ["sql", "SELECT count(*) AS n FROM scores WHERE dataset = 'corridor'"],
    ["sql", "--help"],
])
def test_light_commands_import_no_heavy_library(tmp_path, sample_lake, args):
    out = tmp_path / "probe.json"
    argv = [*args] if args[0].startswith("--") else ["--lake", str(sample_lake), *args]
    done = subprocess.run([sys.executable, "-c", PROBE, ",".join(HEAVY), str(out), *argv], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    got = json.loads(out.read_text())
    assert got == {"code": 0, "heavy": []}, (args, got, done.stderr)
    if args[0] == "sql" and args[1] != "--help":
        assert "123210" in done.stdout  # 10 techniques x 111 x 111 scores


def test_a_heavy_command_does_import_what_it_needs(tmp_path, sample_lake):
    """The probe itself works: `vpr report --help` loads the report module, hence altair."""
    out = tmp_path / "probe.json"
    subprocess.run([sys.executable, "-c", PROBE, ",".join(HEAVY), str(out), "report", "--help"], check=True, capture_output=True,
                   timeout=120)
    assert "altair" in json.loads(out.read_text())["heavy"]


def test_help_lists_every_command_with_its_short_help():
    result = CliRunner().invoke(cli, ["--help"], terminal_width=200)
    assert result.exit_code == 0
    for name, spec in LAZY_COMMANDS.items():
        line = next(ln for ln in result.output.splitlines() if ln.strip().startswith(name + " "))
        assert spec.short_help[:40] in line, line


def test_the_lazy_table_matches_each_commands_own_help():
    for name, spec in LAZY_COMMANDS.items():
        command = load_commands(spec.modules).commands.get(name)
        assert command is not None, f"{spec.modules} register no command {name}"
        assert command.get_short_help_str(10**6) == spec.short_help, name


def test_every_registered_command_is_in_the_lazy_table():
    """A command a module registers but LAZY_COMMANDS lacks would vanish from `vpr`."""
    names: set[str] = set()
    for info in pkgutil.iter_modules(vpr_analytics.cli.__path__):
        if info.name in ("__main__", "main"):
            continue
        module = importlib.import_module(f"vpr_analytics.cli.{info.name}")
        if hasattr(module, "register"):
            group = click.Group()
            module.register(group)
            names |= set(group.commands)
    assert names == set(LAZY_COMMANDS)


def test_an_unknown_command_is_a_usage_error():
    result = CliRunner().invoke(cli, ["no-such-command"])
    assert result.exit_code == 2
    assert "No such command" in result.output
