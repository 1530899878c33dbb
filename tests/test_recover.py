"""`vpr lake recover` brings back every table, row for row, whatever happened to the manifest."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from analysis_commands import ANALYSES, argv_of, build_analysis_lake
from lake_helpers import run

from vpr_analytics.engine import Engine
from vpr_analytics.lake import Lake
from vpr_analytics.lake_check import check_lake
from vpr_analytics.manifest import MANIFEST, history_path, history_versions
from vpr_analytics.schema import all_schemas


def contents(root: Path) -> dict[str, str]:
    """Every declared table's rows, sorted, as text (floats by repr, so every bit counts)."""
    out = {}
    with Engine(root) as engine:
        for table in all_schemas():
            out[table] = repr(engine.query(f'SELECT * FROM "{table}" ORDER BY ALL').rows())
    return out


@pytest.fixture(scope="module")
def template(tmp_path_factory) -> tuple[Path, dict[str, str]]:
    """Two datasets and every result table (each analysis command run once, some twice, so
    the lake also holds retired files), with its contents."""
    root = tmp_path_factory.mktemp("recover") / "lake"
    build_analysis_lake(root, n_queries=40, n_refs=50)
    for _, row in [*ANALYSES, ANALYSES[0], ANALYSES[3]]:
        code, _, err = run(["--lake", str(root), *argv_of(row)])
        assert code == 0, err
    tables = contents(root)
    results = [t.name for t in all_schemas().values() if t.kind == "result"]
    empty = [t for t in results if tables[t] == "[]"]
    assert not empty, f"result tables the analyses left empty: {empty}"
    assert Lake(root).manifest().retired, "the template should hold retired files"
    return root, tables


def _trim(body: dict) -> None:
    body["files"] = dict(list(sorted(body["files"].items()))[:1])


def _damage_text(change):
    def damage(root: Path) -> None:
        path = root / MANIFEST
        path.write_bytes(change(path.read_bytes()))
    return damage


def _edit(change, *, copy: bool = False):
    def damage(root: Path) -> None:
        body = json.loads((root / MANIFEST).read_text())
        change(body)
        text = json.dumps(body, indent=1, sort_keys=True)
        (root / MANIFEST).write_text(text)
        if copy:
            history_path(root, body["version"]).write_text(text)
    return damage


def _delete_all(root: Path) -> None:
    (root / MANIFEST).unlink()
    for version in history_versions(root):
        history_path(root, version).unlink()


def _flip(data: bytes) -> bytes:
    mid = len(data) // 2
    return data[:mid] + bytes(b ^ 0x5A for b in data[mid:mid + 60]) + data[mid + 60:]


DAMAGES = {
    "deleted": lambda root: (root / MANIFEST).unlink(),
    "truncated to half": _damage_text(lambda b: b[: len(b) // 2]),
    "truncated to nothing": _damage_text(lambda b: b""),
    "60 bytes flipped": _damage_text(_flip),
    "overwritten with CSV": _damage_text(lambda b: b"x\n42\n"),
    "valid JSON of the wrong shape": _damage_text(lambda b: b'{"files": "abc"}'),
    "trimmed to one file": _edit(_trim),
    "trimmed to one file, its copy too": _edit(_trim, copy=True),
    "trimmed under a new version": _edit(lambda b: (_trim(b), b.update(version=b["version"] + 1))),
    "an entry outside the lake": _edit(lambda b: b["retired"].update({"/etc/hostname": 0.0})),
    "deleted with every kept copy": _delete_all,
    "deleted, every copy gone, retired entries lost": lambda root: (
        _edit(lambda b: b.update(retired={}), copy=True)(root), _delete_all(root)),
}


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_recover_restores_every_table_row_for_row(template, tmp_path, damage):
    source, before = template
    root = tmp_path / "lake"
    shutil.copytree(source, root)  # copy2: file times too, as a backup tool keeps them
    original = (root / MANIFEST).read_bytes()
    DAMAGES[damage](root)
    left = (root / MANIFEST).read_bytes() if (root / MANIFEST).exists() else None
    if damage not in ("trimmed to one file, its copy too", "trimmed under a new version"):
        with pytest.raises(Exception, match="vpr lake recover"):
            Engine(root)
    assert check_lake(Lake(root)), "the damage must be reported"
    code, out, err = run(["--lake", str(root), "lake", "recover"])
    assert code == 0, out + err
    assert out.startswith("recovered manifest version ")
    assert check_lake(Lake(root)) == []
    assert contents(root) == before
    backups = list(root.glob("_manifest.damaged-*.json"))  # what recover replaced is kept
    assert [b.read_bytes() for b in backups] == ([left] if left is not None else [])
    assert left != original
    # recovering again finds nothing to do; readers and writers work again
    code, out, _ = run(["--lake", str(root), "lake", "recover"])
    assert code == 0 and out.startswith("nothing to recover")
    code, out, err = run(["--lake", str(root), *argv_of(ANALYSES[0][1])])
    assert code == 0, err


def test_recover_names_what_it_cannot_restore(template, tmp_path):
    source, _ = template
    root = tmp_path / "lake"
    shutil.copytree(source, root)
    lake = Lake(root)
    scores = lake.manifest().table_files("scores")
    (root / scores[0]).unlink()  # a committed file gone from disk
    stray = root / "scores" / "dataset=alpha" / "not-a-partition.parquet"
    stray.write_bytes(b"junk")
    _delete_all(root)
    code, out, _ = run(["--lake", str(root), "lake", "recover"])
    assert code == 0, out
    assert f"NOT RESTORED {stray.relative_to(root)}: is not in a partition folder" in out
    assert not stray.exists()
    moved = list((root / "_quarantine").rglob("not-a-partition.parquet"))
    assert len(moved) == 1 and moved[0].read_bytes() == b"junk"  # kept, never deleted
    assert check_lake(lake) == []


def test_recover_reports_files_lost_from_disk(template, tmp_path):
    source, _ = template
    root = tmp_path / "lake"
    shutil.copytree(source, root)
    lake = Lake(root)
    gone = lake.manifest().table_files("outcomes")[0]
    (root / gone).unlink()
    (root / MANIFEST).write_bytes(b"")
    code, out, _ = run(["--lake", str(root), "lake", "recover"])
    assert code == 1  # the state is back, less a file no copy of which exists
    assert f"LOST {gone}: listed by _manifest." in out
    assert gone not in lake.manifest().files and check_lake(lake) == []


def test_of_one_partition_the_newest_transaction_wins(make_lake):
    import os

    import numpy as np

    lake = make_lake("d", {"a": np.eye(3), "b": np.eye(3)}, [[0], [1], [2]])
    root = lake.root
    first = root / next(f for f in lake.manifest().table_files("scores") if "technique=a" in f)
    folder = first.parent
    later = folder / "part-29991231T235959-1-ffffffff-0.parquet"  # a later second, an older file time
    latest = folder / "part-29991231T235959-2-00000000-0.parquet"  # the same second, a newer file time
    for path, mtime in ((later, 1_000_000_000), (latest, 2_000_000_000)):
        path.write_bytes(first.read_bytes())
        os.utime(path, ns=(mtime * 10**9, mtime * 10**9))
    _delete_all(root)
    code, out, _ = run(["--lake", str(root), "lake", "recover"])
    assert code == 0, out
    listed = set(lake.manifest().files)
    assert str(latest.relative_to(root)) in listed
    assert not ({str(first.relative_to(root)), str(later.relative_to(root))} & listed)
    assert f"NOT RESTORED {first.relative_to(root)}: a later transaction wrote the same partition" in out
    assert check_lake(lake) == []
