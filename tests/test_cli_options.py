"""Repeated options, across every command of the click tree: an option that takes one value
refuses a second (`Error: --radius given twice (5, then 6); it takes one value`, exit 1,
before the command runs); a repeatable one takes them all. -d/--dataset is repeatable on
the commands that handle several datasets, and then they handle all of them."""

from __future__ import annotations

import io
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import click
import polars as pl
import pytest

from tests.analysis_commands import build_analysis_lake
from vpr_analytics.cli.main import LAZY_COMMANDS, cli, load_commands, main
from vpr_analytics.cli.options import VprOption

# the commands whose -d/--dataset takes several datasets (README: "Several datasets")
MULTI_DATASET = {"metrics", "pr-curve", "complementarity", "complementarity bounds", "oracle", "mcnemar",
                 "leaderboard", "report", "chart"}


def walk(command: click.Command, path: tuple[str, ...]) -> list[tuple[tuple[str, ...], click.Command]]:
    out = [(path, command)]
    if isinstance(command, click.Group):
        for name in sorted(command.commands):
            out += walk(command.commands[name], (*path, name))
    return out


def every_command() -> list[tuple[tuple[str, ...], click.Command]]:
    """The group itself and every command and subcommand `vpr` has (all lazy modules loaded)."""
    found = [((), cli)]
    for name, spec in sorted(LAZY_COMMANDS.items()):
        found += walk(load_commands(spec.modules).commands[name], (name,))
    return found


COMMANDS = every_command()


def is_help(param: click.Parameter) -> bool:
    return isinstance(param, click.Option) and "--help" in param.opts


def run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    code = 0
    with redirect_stdout(out), redirect_stderr(err):
        try:
            main(argv)
        except SystemExit as exc:
            code = int(exc.code or 0)
    return code, out.getvalue(), err.getvalue()


def option_cases(multiple: bool) -> list[tuple[str, list[str], str]]:
    cases = []
    for path, command in COMMANDS:
        for param in command.params:
            if isinstance(param, VprOption) and not param.is_eager and not param.count and param.multiple == multiple:
                cases.append((" ".join(path) or "vpr", list(path), param.opts[0]))
    return cases


def test_the_walk_sees_every_command() -> None:
    names = {" ".join(p) for p, _ in COMMANDS}
    assert {"", "metrics", "ingest matrix", "ingest tutorial", "complementarity bounds", "lake recover", "pipeline",
            "vote", "switchfuse"} <= names
    assert len(names) > 25


def test_every_option_is_a_vpr_option() -> None:
    plain = [f"{' '.join(p) or 'vpr'} {param.opts[0]}" for p, c in COMMANDS for param in c.params
             if isinstance(param, click.Option) and not is_help(param) and not isinstance(param, VprOption)]
    assert not plain, f"options made without cli/options.py (they would accept a second value): {plain}"


def _argv(path: list[str], flag: str, param: click.Option, values: tuple[str, str]) -> list[str]:
    given = [flag, flag] if param.is_flag else [flag, values[0], flag, values[1]]
    # a global option before the command; a command's after it (nonexistent lake: nothing can run)
    return [*given, "datasets"] if not path else ["--lake", "/nonexistent/lake", *path, *given]


@pytest.mark.parametrize("where, path, flag", option_cases(multiple=False))
def test_an_option_given_twice_is_refused(where: str, path: list[str], flag: str) -> None:
    command = dict((" ".join(p), c) for p, c in COMMANDS)[" ".join(path)]
    param = next(p for p in command.params if isinstance(p, VprOption) and p.opts[0] == flag)
    code, out, err = run(_argv(path, flag, param, ("5", "6")))
    assert code == 1, (where, flag, err)
    name = param.display_name
    shown = "5, then 6" if not param.is_flag else (
        f"{param.opts[0]}, then {param.opts[0]}" if not param.secondary_opts else f"{param.opts[0]}, then {param.opts[0]}")
    assert err.strip().splitlines()[-1].endswith(f"Error: {name} given twice ({shown}); it takes one value"), (where, err)
    assert out == ""


@pytest.mark.parametrize("where, path, flag", option_cases(multiple=True))
def test_a_repeatable_option_takes_every_value(where: str, path: list[str], flag: str) -> None:
    command = dict((" ".join(p), c) for p, c in COMMANDS)[" ".join(path)]
    param = next(p for p in command.params if isinstance(p, VprOption) and p.opts[0] == flag)
    code, _, err = run(_argv(path, flag, param, ("zz1", "zz2")))
    assert "given twice" not in err, (where, err)


def test_the_messages_name_the_values_and_both_spellings() -> None:
    code, _, err = run(["--lake", "/nonexistent", "ingest", "matrix", "s.npy", "-d", "x", "-t", "a", "--radius", "5",
                        "--radius", "6"])
    assert code == 1 and err.strip() == "Error: --radius given twice (5, then 6); it takes one value"
    code, _, err = run(["--lake", "/nonexistent", "mcnemar", "-d", "x", "--save", "--no-save"])
    assert err.strip() == "Error: --save/--no-save given twice (--save, then --no-save); it takes one value"
    code, _, err = run(["--lake", "/nonexistent", "switchhit", "-d", "x", "--bins", "3", "--bins=4", "--bins", "5"])
    assert err.strip() == "Error: --bins given 3 times (3, 4, then 5); it takes one value"
    code, _, err = run(["--lake", "a", "--lake", "b", "datasets"])
    assert code == 1 and err.strip() == "Error: --lake given twice (a, then b); it takes one value"
    code, _, err = run(["--lake", "/nonexistent", "vote", "-d", "a", "--dataset", "b"])
    assert code == 1 and err.strip() == "Error: --dataset given twice (a, then b); it takes one value"


def test_the_commands_that_take_several_datasets() -> None:
    multi = {" ".join(p) for p, c in COMMANDS for param in c.params
             if isinstance(param, click.Option) and "--dataset" in param.opts and param.multiple}
    assert multi == MULTI_DATASET


@pytest.fixture(scope="module")
def two(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("two") / "lake"
    build_analysis_lake(root, n_queries=30, n_refs=40)
    return root


def csv(root: Path, *args: str) -> pl.DataFrame:
    code, out, err = run(["--lake", str(root), *args, "--format", "csv"])
    assert code == 0, err
    return pl.read_csv(io.StringIO(out))


@pytest.mark.parametrize("args", [
    ["metrics", "--no-save"],
    ["metrics", "--sweep", "tolerance=0,1", "--no-save"],
    ["pr-curve", "-t", "hog"],
    ["oracle", "--size", "2", "--no-save"],
    ["mcnemar", "--no-save"],
    ["leaderboard", "--no-save"],
    ["complementarity", "--no-save"],
])
def test_several_datasets_give_every_datasets_rows(two: Path, args: list[str]) -> None:
    both = csv(two, *args[:1], "-d", "alpha", "-d", "beta", *args[1:])
    alone = [csv(two, *args[:1], "-d", ds, *args[1:]) for ds in ("alpha", "beta")]
    assert both.columns[0] == "dataset" and both["dataset"].unique(maintain_order=True).to_list() == ["alpha", "beta"]
    for ds, single in zip(("alpha", "beta"), alone, strict=True):
        rows = both.filter(pl.col("dataset") == ds)
        if "dataset" not in single.columns:  # one dataset: the columns as ever, no dataset column
            rows = rows.drop("dataset")
        assert rows.equals(single), (ds, args)
