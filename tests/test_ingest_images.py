"""`vpr ingest images`: a GardensPoint-layout folder built here, missing data, bad images, cache, Nordland."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from tests.conftest import NORDLAND, VPRBENCH, require_shared
from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError

N_FRAMES = 6


def make_gardens(root: Path, n: int = N_FRAMES) -> Path:
    """GardensPoint layout: day_right/ and night_right/ with n small frames; night = darker, noisy day."""
    rng = np.random.default_rng(0)
    folder = root / "GardensPoint"
    for side in ("day_right", "night_right"):
        (folder / side).mkdir(parents=True)
    for i in range(n):
        day = cv2.resize(rng.integers(0, 256, (6, 8, 3), dtype=np.uint8), (64, 48), interpolation=cv2.INTER_LINEAR)
        night = np.clip(day * 0.6 + rng.normal(0, 4, day.shape), 0, 255).astype(np.uint8)
        cv2.imwrite(str(folder / "day_right" / f"Image{i:03d}.jpg"), day)
        cv2.imwrite(str(folder / "night_right" / f"Image{i:03d}.jpg"), night)
    return root


def run(args: list[str]):
    result = CliRunner().invoke(cli, args)
    if result.exception is not None and not isinstance(result.exception, (VprError, SystemExit)):
        raise result.exception
    return result


def rows(output: str) -> list[dict[str, str]]:
    start = output.index("dataset,")
    return list(csv.DictReader(io.StringIO(output[start:])))


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*") if p.is_file()}


def test_gardens_layout_ingests_and_caches(tmp_path):
    data = make_gardens(tmp_path / "raw")
    lake = tmp_path / "lake"
    args = ["--lake", str(lake), "ingest", "images", "--dataset", "gardens", "--data-dir", str(data), "--quiet",
            "--format", "csv"]
    first = run(args)
    assert first.exit_code == 0, first.output
    out = rows(first.output)
    assert [r["technique"] for r in out] == ["hog", "cohog", "sad"]  # the default techniques
    assert all(r["described"] == str(2 * N_FRAMES) and r["cached"] == "0" for r in out)
    with Engine(lake) as eng:
        ds = eng.query("SELECT n_queries, n_refs, gt_kind FROM datasets WHERE dataset = 'gardens'")
        n_gt = eng.query("SELECT count(*) AS n FROM ground_truth WHERE dataset = 'gardens'")["n"][0]
        scores = eng.query("SELECT technique, query_id, ref_id, similarity FROM scores ORDER BY ALL")
        n_desc = eng.query("SELECT count(*) AS n FROM descriptors WHERE dataset = 'gardens'")["n"][0]
    assert ds.rows() == [(N_FRAMES, N_FRAMES, "tolerance")]
    # +-2 frames over 6 frames: 3 + 4 + 5 + 5 + 4 + 3 acceptable refs
    assert n_gt == 24
    assert scores.height == 3 * N_FRAMES * N_FRAMES and n_desc == 3 * 2 * N_FRAMES
    again = run(args)
    assert again.exit_code == 0, again.output
    assert all(r["described"] == "0" and r["cached"] == str(2 * N_FRAMES) for r in rows(again.output))
    with Engine(lake) as eng:
        assert eng.query("SELECT technique, query_id, ref_id, similarity FROM scores ORDER BY ALL").equals(scores)


def test_makefile_style_invocation_and_prefix(tmp_path):
    data = make_gardens(tmp_path / "raw")
    lake = tmp_path / "lake"
    result = run(["--lake", str(lake), "ingest", "images", "--dataset", "gardens", "--data-dir", str(data),
                  "--techniques", "sad,hog_vprbench", "--prefix", "img_", "--into", "gp_test", "--quiet",
                  "--format", "csv"])
    assert result.exit_code == 0, result.output
    assert [r["technique"] for r in rows(result.output)] == ["img_sad", "img_hog_vprbench"]
    assert {r["dataset"] for r in rows(result.output)} == {"gp_test"}


def test_missing_folder_says_where_it_looked_and_how_to_get_it(tmp_path):
    lake = tmp_path / "lake"
    result = run(["--lake", str(lake), "ingest", "images", "--dataset", "gardens", "--data-dir", str(tmp_path / "none")])
    assert result.exit_code == 1
    text = str(result.exception)
    assert str(tmp_path / "none" / "GardensPoint") in text and str(tmp_path / "none" / "gardens") in text
    assert "vpr fetch gardens" in text and "https://" in text
    assert not lake.exists()


def test_corrupt_image_names_the_file_and_leaves_the_lake(tmp_path):
    data = make_gardens(tmp_path / "raw")
    lake = tmp_path / "lake"
    base = ["--lake", str(lake), "ingest", "images", "--dataset", "gardens", "--data-dir", str(data), "--quiet"]
    assert run([*base, "--techniques", "sad"]).exit_code == 0
    before = snapshot(lake)
    bad = data / "GardensPoint" / "night_right" / "Image003.jpg"
    bad.write_bytes(b"\xff\xd8 truncated jpeg")
    result = run([*base, "--techniques", "sad,hog"])
    assert result.exit_code == 1
    assert str(bad) in str(result.exception) and "not a readable image" in str(result.exception)
    assert snapshot(lake) == before


def test_different_ground_truth_needs_replace(tmp_path):
    data = make_gardens(tmp_path / "raw")
    lake = tmp_path / "lake"
    base = ["--lake", str(lake), "ingest", "images", "--dataset", "gardens", "--data-dir", str(data), "--quiet",
            "--techniques", "sad"]
    assert run(base).exit_code == 0
    reg = tmp_path / "reg.toml"
    reg.write_text('[datasets.gardens]\nextends = "gardens"\ngt = { rule = "tolerance", n = 0 }\n')
    result = run([*base, "--registry", str(reg)])
    assert result.exit_code == 1 and "--replace-dataset" in str(result.exception)
    assert run([*base, "--registry", str(reg), "--replace-dataset"]).exit_code == 0
    with Engine(lake) as eng:
        assert eng.query("SELECT count(*) AS n FROM ground_truth")["n"][0] == N_FRAMES


def test_bad_technique_parameter_is_one_line(tmp_path):
    data = make_gardens(tmp_path / "raw")
    result = run(["--lake", str(tmp_path / "lake"), "ingest", "images", "--dataset", "gardens", "--data-dir",
                  str(data), "--techniques", "sad", "--param", "sad.width=30"])
    assert result.exit_code == 1 and "multiples of patch" in str(result.exception)
    result = run(["--lake", str(tmp_path / "lake"), "ingest", "images", "--dataset", "gardens", "--data-dir",
                  str(data), "--param", "oops"])
    assert result.exit_code == 1 and "TECHNIQUE.NAME=VALUE" in str(result.exception)


@pytest.mark.slow
def test_corridor_gt_matches_vprbench(tmp_path):
    require_shared(VPRBENCH)
    lake = tmp_path / "lake"
    result = run(["--lake", str(lake), "ingest", "images", "--dataset", "corridor", "--data-dir",
                  str(VPRBENCH / "datasets"), "--techniques", "sad", "--quiet", "--format", "csv"])
    assert result.exit_code == 0, result.output
    with Engine(lake) as eng:
        assert eng.query("SELECT n_queries, n_refs, gt_kind FROM datasets").rows() == [(111, 111, "vprbench_npy")]


@pytest.mark.slow
def test_nordland_subset_by_registry_override(tmp_path):
    require_shared(NORDLAND)
    reg = tmp_path / "reg.toml"
    # frames 00010 ... 00490: 49 per season
    reg.write_text('[datasets.nordland_small]\nextends = "nordland"\nglob = "images-00[0-4][0-9]0.png"\n')
    lake = tmp_path / "lake"
    result = run(["--lake", str(lake), "ingest", "images", "--dataset", "nordland_small", "--registry", str(reg),
                  "--data-dir", str(NORDLAND.parent), "--techniques", "hog,sad", "--quiet", "--format", "csv"])
    assert result.exit_code == 0, result.output
    out = rows(result.output)
    assert [(r["technique"], r["n_queries"], r["n_refs"]) for r in out] == [("hog", "49", "49"), ("sad", "49", "49")]
    with Engine(lake) as eng:
        # +-2 frames over 49 frames: 49 * 5 - 2 * (2 + 1)
        assert eng.query("SELECT count(*) AS n FROM ground_truth")["n"][0] == 49 * 5 - 6
