"""Readers never return numbers from damaged files: a file whose content differs from the
manifest's hash is refused before any query reads it."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from analysis_commands import build_analysis_lake
from lake_helpers import run

from vpr_analytics.engine import Engine
from vpr_analytics.lake import Lake


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("verify") / "lake"
    build_analysis_lake(root, n_queries=30, n_refs=40)
    return root


def _flip(path: Path, *, keep_time: bool = False) -> None:
    st = path.stat()
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    for i in range(60):
        data[mid + i] ^= 0xFF
    path.write_bytes(bytes(data))
    if keep_time:
        os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))


def _rewrite_one_value(path: Path) -> None:
    """A valid Parquet file, same schema and rows, one number changed."""
    table = pq.read_table(path)
    col = table.schema.names.index("similarity") if "similarity" in table.schema.names else None
    if col is None:
        name = next(f.name for f in table.schema if pa.types.is_boolean(f.type))
        values = table.column(name).to_pylist()
        values[0] = not values[0]
        table = table.set_column(table.schema.names.index(name), name, pa.array(values, table.schema.field(name).type))
    else:
        values = table.column(col).to_pylist()
        values[0] = values[0] + 0.5
        table = table.set_column(col, "similarity", pa.array(values, table.schema.field(col).type))
    pq.write_table(table, path)


DAMAGES = {
    "60 bytes flipped": _flip,
    "60 bytes flipped, time kept": lambda p: _flip(p, keep_time=True),
    "truncated to half": lambda p: os.truncate(p, p.stat().st_size // 2),
    "emptied": lambda p: os.truncate(p, 0),
    "bytes appended": lambda p: p.write_bytes(p.read_bytes() + b"\0" * 16),
    "rewritten with one value changed": _rewrite_one_value,
    "deleted": lambda p: p.unlink(),
}

# (table damaged, commands that read it)
READERS = {
    "scores": [["sql", "SELECT min(similarity) FROM scores WHERE dataset = 'alpha'"],
               ["sql", "SELECT count(*) FROM read_parquet('{root}/scores/*/*/*.parquet')"],
               ["metrics", "-d", "alpha"], ["fuse", "-d", "alpha"], ["vote", "-d", "alpha", "--scheme", "borda"]],
    "outcomes": [["sql", "SELECT avg(correct::INT) FROM outcomes"], ["complementarity", "-d", "alpha"],
                 ["mcnemar", "-d", "alpha"], ["switchhit", "-d", "alpha", "-t", "hog,calc"],
                 ["oracle", "-d", "alpha", "--size", "2"]],
}
CASES = [(table, damage, cmd) for table, cmds in READERS.items() for damage in DAMAGES for cmd in cmds]


@pytest.mark.parametrize("table, damage, command", CASES, ids=[f"{t}-{d}-{' '.join(c[:1])}{i}" for i, (t, d, c) in enumerate(CASES)])
def test_a_damaged_file_is_refused_before_it_is_read(template, tmp_path, table, damage, command):
    root = tmp_path / "lake"
    shutil.copytree(template, root)
    victim = next(f for f in Lake(root).manifest().table_files(table) if "dataset=alpha" in f)
    DAMAGES[damage](root / victim)
    code, out, err = run(["--lake", str(root), *[a.format(root=root) for a in command], "--format", "csv"])
    assert code == 1, (out, err)
    problem = "is missing" if damage == "deleted" else "content does not match the manifest"
    assert err.splitlines()[-1] == f"Error: {root / victim}: {problem}; run `vpr lake check`", err
    assert out == ""  # not one number printed


def test_a_query_that_does_not_name_the_damaged_table_still_runs(template, tmp_path):
    root = tmp_path / "lake"
    shutil.copytree(template, root)
    victim = Lake(root).manifest().table_files("scores")[0]
    _flip(root / victim)
    code, out, err = run(["--lake", str(root), "sql", "--format", "csv", "SELECT count(*) AS n FROM outcomes"])
    assert code == 0, err
    assert out.splitlines() == ["n", str(5 * 30 + 5 * 40)]


def test_a_fresh_process_detects_damage_that_kept_size_and_time(template, tmp_path):
    root = tmp_path / "lake"
    shutil.copytree(template, root)
    victim = Lake(root).manifest().table_files("scores")[0]
    with Engine(root) as engine:  # verified once in this process
        engine.query("SELECT count(*) FROM scores")
    _flip(root / victim, keep_time=True)
    proc = subprocess.run([sys.executable, "-m", "vpr_analytics.cli", "--lake", str(root), "sql",
                           "SELECT max(similarity) FROM scores"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and proc.stdout == ""
    assert proc.stderr.splitlines() == [f"Error: {root / victim}: content does not match the manifest; "
                                        "run `vpr lake check`"]


def test_a_file_changed_after_it_was_verified_is_verified_again(template, tmp_path):
    root = tmp_path / "lake"
    shutil.copytree(template, root)
    victim = Lake(root).manifest().table_files("outcomes")[0]
    with Engine(root) as engine:
        engine.query("SELECT count(*) FROM outcomes")
    _rewrite_one_value(root / victim)  # a new mtime and size
    with Engine(root) as engine, pytest.raises(Exception, match="content does not match the manifest"):
        engine.query("SELECT count(*) FROM outcomes")
