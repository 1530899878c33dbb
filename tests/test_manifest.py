"""Every manifest path is confined to the lake, every shape problem is one error line, and no
state of the manifest makes a command read or delete what it must not."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from lake_helpers import every_file, run

from vpr_analytics.errors import VprError
from vpr_analytics.ingest.core import TechniqueMatrix, ingest
from vpr_analytics.ingest.ground_truth import GroundTruth
from vpr_analytics.lake import Lake
from vpr_analytics.lake_check import check_lake
from vpr_analytics.manifest import MANIFEST, ManifestError, entry_problem, history_path

GT = [[0], [1], [2]]


@pytest.fixture
def lake(make_lake) -> Lake:
    rng = np.random.default_rng(1)
    return make_lake("d", {"a": rng.random((3, 4)), "b": rng.random((3, 4))}, GT)


def edit_manifest(lake: Lake, change, *, also_copy: bool = False) -> None:
    """Rewrite `_manifest.json` with `change(body)`; with `also_copy`, its kept copy too (an
    attacker who edits both)."""
    path = lake.root / MANIFEST
    body = json.loads(path.read_text())
    change(body)
    text = json.dumps(body, indent=1, sort_keys=True)
    path.write_text(text)
    if also_copy:
        history_path(lake.root, body["version"]).write_text(text)


def vpr(lake: Lake, *args: str) -> tuple[int, str, str]:
    return run(["--lake", str(lake.root), *args])


def assert_one_error(err: str, *parts: str) -> None:
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), err
    assert "internal error" not in err and "Traceback" not in err, err
    for part in parts:
        assert part in lines[0], (part, err)


def ingest_again(lake: Lake) -> None:
    gt = GroundTruth.from_lists(GT, 4, kind="t", source="t")
    ingest(lake, "d", gt, [TechniqueMatrix("a", np.eye(3, 4), "x", "x")], source="again")


@pytest.mark.parametrize("entry, why", [
    ("/etc/hostname", "is an absolute path"),
    ("scores/../../elsewhere/file.parquet", "is not a normalised relative path"),
    ("../outside.parquet", "is not a normalised relative path"),
    ("scores//x.parquet", "is not a normalised relative path"),
    ("scores/./x.parquet", "is not a normalised relative path"),
    ("scores\\..\\x.parquet", "contains a NUL or a backslash"),
    ("_manifest.json", "is not a .parquet file inside a table folder"),
    (".staging/x/y.parquet", "is not inside a table folder"),
    ("scores", "is not a .parquet file inside a table folder"),
])
def test_paths_outside_the_lake_are_refused_and_never_deleted(lake, tmp_path, entry, why):
    victim = tmp_path / "elsewhere" / "file.parquet"
    victim.parent.mkdir()
    victim.write_bytes(b"precious")
    assert entry_problem(entry) is not None and why in entry_problem(entry)
    for kind in ("retired", "files"):
        edit_manifest(lake, lambda b, k=kind: b[k].update({entry: 0.0 if k == "retired" else
                                                            {"rows": 1, "sha256": "0" * 64}}), also_copy=True)
        before = every_file(lake.root)
        code, out, _ = vpr(lake, "lake", "check")
        assert code == 1 and f"{kind} entry {entry!r} {why}" in out, out
        for args in (["lake", "repair"], ["sql", "SELECT count(*) FROM scores"], ["metrics", "-d", "d"]):
            code, _, err = vpr(lake, *args)
            assert code == 1, args
            assert_one_error(err, str(lake.root / MANIFEST), f"{kind} entry {entry!r}", why)
        with pytest.raises(ManifestError):
            ingest_again(lake)
        assert every_file(lake.root) == before and victim.read_bytes() == b"precious"
        edit_manifest(lake, lambda b, k=kind: b[k].pop(entry), also_copy=True)


def test_symlinks_leading_out_are_refused_and_never_followed(lake, tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "part-x-0.parquet").write_bytes(b"precious")
    part = lake.root / "scores" / "dataset=d" / "technique=evil"
    part.symlink_to(outside, target_is_directory=True)
    rel = "scores/dataset=d/technique=evil/part-x-0.parquet"
    edit_manifest(lake, lambda b: b["retired"].update({rel: 0.0}), also_copy=True)
    code, out, _ = vpr(lake, "lake", "check")
    assert code == 1 and f"retired entry {rel!r} passes through a symlink leading out of the lake" in out
    code, _, err = vpr(lake, "lake", "repair")
    assert code == 1
    assert_one_error(err, "symlink leading out of the lake")
    assert (outside / "part-x-0.parquet").read_bytes() == b"precious"
    # a file symlinked out, listed as live: readers refuse it rather than read it
    edit_manifest(lake, lambda b: b["retired"].pop(rel), also_copy=True)
    part.unlink()
    victim = next(f for f in lake.manifest().files if f.startswith("scores/"))
    (lake.root / victim).unlink()
    (lake.root / victim).symlink_to(outside / "part-x-0.parquet")
    code, _, err = vpr(lake, "sql", "SELECT count(*) FROM scores")
    assert code == 1
    assert_one_error(err, f"files entry {victim!r} is a symlink leading out of the lake")


SHAPES = [
    (b"[]", "is not a JSON object (got list)"),
    (b"null", "is not a JSON object (got NoneType)"),
    (b"42", "is not a JSON object (got int)"),
    (b'"x"', "is not a JSON object (got str)"),
    (b'{"files": "abc"}', "has no 'version' key"),
    (b'{"version": 1, "files": "abc", "retired": {}}', "'files' is not an object (got str)"),
    (b'{"version": "1", "files": {}, "retired": {}}', "'version' is not a non-negative integer (got str)"),
    (b'{"version": true, "files": {}, "retired": {}}', "'version' is not a non-negative integer (got bool)"),
    (b'{"version": -1, "files": {}, "retired": {}}', "'version' is not a non-negative integer"),
    (b'{"version": 1, "files": {}, "retired": []}', "'retired' is not an object (got list)"),
    (b'{"version": 1, "files": {"scores/d=1/x.parquet": 1}, "retired": {}}', "has int for its metadata"),
    (b'{"version": 1, "files": {"scores/d=1/x.parquet": {"rows": 1}}, "retired": {}}', "has no 'sha256'"),
    (b'{"version": 1, "files": {"scores/d=1/x.parquet": {"rows": -1, "sha256": ""}}, "retired": {}}',
     "has no non-negative integer 'rows'"),
    (b'{"version": 1, "files": {}, "retired": {"scores/d=1/x.parquet": "soon"}}', "retirement time that is not a number"),
    (b'{"version": 1, "files": {}, "retired": {}, "format": 2}', "has format 2"),
    (b'{"version": 1, "files": {}, "retired": {}, "extra": 1}', "has unknown keys ['extra']"),
    (b"{", "is not valid JSON"),
    (b"", "is not valid JSON"),
    (b"x\n42\n", "is not valid JSON"),  # what `COPY (SELECT 42 AS x) TO '_manifest.json' (FORMAT csv)` wrote
    (b"\xff\xfe\x00", "is not valid JSON"),
    (b"[" * 100_000, "is not valid JSON"),
]


@pytest.mark.parametrize("text, problem", SHAPES)
def test_every_shape_problem_is_one_error_line(lake, text, problem):
    (lake.root / MANIFEST).write_bytes(text)
    before = every_file(lake.root)
    for args in (["sql", "SELECT 1"], ["metrics", "-d", "d"], ["lake", "repair"], ["datasets"]):
        code, _, err = vpr(lake, *args)
        assert code == 1
        assert_one_error(err, f"{lake.root / MANIFEST}:", problem, "vpr lake recover")
    code, out, _ = vpr(lake, "lake", "check")
    assert code == 1 and out.startswith(f"DAMAGED {MANIFEST}") and problem in out
    assert every_file(lake.root) == before


def test_a_lost_manifest_is_damage_and_nothing_is_deleted(lake):
    (lake.root / MANIFEST).unlink()
    before = every_file(lake.root)
    n_data = sum(1 for f in before if f.endswith(".parquet"))
    code, out, _ = vpr(lake, "lake", "check")
    assert code == 1 and f"no manifest, but {n_data} data file(s) on disk" in out
    for args in (["lake", "repair"], ["sql", "SELECT count(*) FROM scores"]):
        code, _, err = vpr(lake, *args)
        assert code == 1
        assert_one_error(err, "missing, but the lake holds", "vpr lake recover")
    with pytest.raises(ManifestError, match="missing, but the lake holds"):
        ingest_again(lake)
    assert every_file(lake.root) == before


def test_a_trimmed_manifest_is_damage_and_its_files_are_kept(lake):
    files = sorted(lake.manifest().files)
    keep = files[0]
    # trimmed in place: it no longer equals the copy kept at its commit
    edit_manifest(lake, lambda b: b.update(files={keep: b["files"][keep]}))
    code, _, err = vpr(lake, "sql", "SELECT count(*) FROM scores")
    assert code == 1 and "differs from _manifest." in err
    # trimmed together with its copy (or under a new version): the files it lost are named
    edit_manifest(lake, lambda b: None, also_copy=True)
    problems = check_lake(lake)
    assert sorted(p.file for p in problems) == files[1:]
    assert all("not in the manifest" in p.problem for p in problems)
    before = every_file(lake.root)
    code, _, _ = vpr(lake, "lake", "repair")
    assert code == 0
    assert all(every_file(lake.root).get(f) == before[f] for f in files)  # every data file is still there


def test_repair_removes_only_what_never_committed(lake):
    # a writer killed between its moves and its commit: its staging folder marks its files
    txn = "20000101T000000-1-deadbeef"
    staged = lake.root / "scores" / "dataset=d" / "technique=a" / f"part-{txn}-0.parquet"
    staged.write_bytes(b"never committed")
    (lake.root / ".staging" / txn).mkdir(parents=True)
    # a file no writer is staging and no manifest lists: it may hold committed data
    orphan = lake.root / "scores" / "dataset=d" / "technique=a" / "part-20000101T000001-1-cafe-0.parquet"
    orphan.write_bytes((lake.root / next(iter(lake.manifest().table_files("scores")))).read_bytes())
    assert set(lake.leftovers()) == {staged, lake.root / ".staging" / txn}
    assert [p.file for p in check_lake(lake)] == [str(orphan.relative_to(lake.root))]
    lake.repair()
    assert not staged.exists() and not (lake.root / ".staging").exists()
    assert orphan.exists()


def test_retired_files_go_after_their_grace_and_stay_inside_the_lake(lake):
    old = lake.manifest().files
    ingest_again(lake)  # the dataset is replaced: its files are retired, not yet deleted
    retired = lake.manifest().retired
    assert set(retired) == set(old) and all((lake.root / f).is_file() for f in retired)
    lake.repair()
    assert lake.manifest().retired == {} and not any((lake.root / f).exists() for f in old)


def test_versions_rise_above_every_kept_copy(lake):
    versions = []
    for _ in range(7):
        ingest_again(lake)
        versions.append(lake.manifest().version)
    assert versions == sorted(versions) and len(set(versions)) == 7
    kept = sorted(int(p.name.split(".")[1]) for p in lake.root.glob("_manifest.*.json"))
    assert kept == list(range(versions[-1] - 4, versions[-1] + 1))
    assert history_path(lake.root, versions[-1]).read_bytes() == (lake.root / MANIFEST).read_bytes()


def test_manifest_error_is_a_vpr_error():
    assert issubclass(ManifestError, VprError)
    assert entry_problem("scores/dataset=d/technique=a/part-x-0.parquet") is None
    assert os.sep == "/"  # the lake's paths are POSIX paths
    assert Path("a") != Path("b")
