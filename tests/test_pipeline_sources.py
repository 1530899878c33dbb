"""`vpr pipeline` never silently reuses a dataset from another source or with techniques missing."""

from __future__ import annotations

import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from test_ingest_vprbench import gt_array, precomputed, save_py2_style

from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError
from vpr_analytics.ingest.provenance import Provenance, classify, mismatch
from vpr_analytics.ingest.sample import SAMPLE_SOURCE
from vpr_analytics.ingest.vprbench import DESCRIPTOR
from vpr_analytics.report.build import SECTION_MODULES

REPO = Path(__file__).resolve().parents[1]
GT = [[0], [1], [2, 3], [3]]  # 4 queries x 4 refs


def corridor_images(root: Path) -> Path:
    """A tiny Corridor in the registry's layout: query/, ref/ (4 images each) and its VPR-Bench GT."""
    rng = np.random.default_rng(1)
    folder = root / "corridor"
    for side in ("query", "ref"):
        (folder / side).mkdir(parents=True)
    for i in range(4):
        img = cv2.resize(rng.integers(0, 256, (4, 6), dtype=np.uint8), (96, 64), interpolation=cv2.INTER_LINEAR)
        cv2.imwrite(str(folder / "query" / f"{i}.jpg"), img)
        cv2.imwrite(str(folder / "ref" / f"{i}.jpg"), np.clip(img * 0.9 + 5, 0, 255).astype(np.uint8))
    save_py2_style(folder / "ground_truth_new.npy", gt_array(GT))
    return root


def corridor_vprbench(root: Path) -> Path:
    """A VPR-Bench tree holding a 4 x 4 `corridor` with two techniques."""
    rng = np.random.default_rng(2)
    save_py2_style(root / "datasets" / "corridor" / "ground_truth_new.npy", gt_array(GT))
    for tech in ("HOG", "NetVLAD"):
        save_py2_style(root / "precomputed_matches" / "corridor" / tech / "precomputed_data_corrected.npy",
                       precomputed(rng.random((4, 4))))
    return root


def pipeline(lake: Path, tmp_path: Path, *args: str):
    result = CliRunner().invoke(cli, ["--lake", str(lake), "pipeline", "--out", str(tmp_path / "r.html"), *args])
    if result.exception is not None and not isinstance(result.exception, (VprError, SystemExit)):
        raise result.exception
    return result


def error(result) -> str:
    """The one line `vpr` prints for a VprError."""
    assert result.exit_code == 1 and isinstance(result.exception, VprError), (result.output, result.exception)
    return f"Error: {result.exception}"


def lake_state(lake: Path) -> tuple[str, list[str], str]:
    with Engine(lake) as eng:
        d = eng.query("SELECT source, ingested_at FROM datasets WHERE dataset = 'corridor'")
        t = eng.query("SELECT technique FROM techniques WHERE dataset = 'corridor' ORDER BY technique")
    return str(d["source"][0]), t["technique"].to_list(), str(d["ingested_at"][0])


@pytest.fixture(scope="module")
def sample_lake(tmp_path_factory) -> Path:
    """A lake after `vpr pipeline --sample` (every analysis, the report)."""
    tmp = tmp_path_factory.mktemp("sample-pipeline")
    result = pipeline(tmp / "lake", tmp, "--sample")
    assert result.exit_code == 0, result.output
    # the sample holds what every section needs: the report has them all, in display order
    # ... but Sequences, drawn only when the lake holds sequence techniques (`vpr seqmatch`,
    # which the pipeline does not run: docs/methods.md §13)
    every = ", ".join(module.SECTION[0] for module in SECTION_MODULES if module.SECTION[0] != "sequences")
    assert f"sections {every})" in result.stderr
    return tmp / "lake"


def copy_lake(src: Path, dst: Path) -> Path:
    subprocess.run(["cp", "-a", str(src), str(dst)], check=True)
    return dst


def test_the_sample_pipeline_is_reused_by_a_second_sample_run(sample_lake, tmp_path):
    lake = copy_lake(sample_lake, tmp_path / "lake")
    before = lake_state(lake)
    result = pipeline(lake, tmp_path, "--sample")
    assert result.exit_code == 0, result.output
    assert "already has dataset corridor from the embedded sample" in result.stderr
    assert "reusing it" in result.stderr
    assert lake_state(lake) == before  # not ingested again


def test_images_after_the_sample_stop_with_what_the_lake_holds(sample_lake, tmp_path):
    lake = copy_lake(sample_lake, tmp_path / "lake")
    before = lake_state(lake)
    data = corridor_images(tmp_path / "raw")
    result = pipeline(lake, tmp_path, "--dataset", "corridor", "--data-dir", str(data), "--techniques", "sad")
    err = error(result)
    assert err.count("\n") == 0, err
    assert err.startswith("Error: lake ")
    assert "already has dataset corridor from the embedded sample (10 technique(s)" in err
    assert f"this run asks for image folders at {data / 'corridor'} (1 technique(s): sad)" in err
    assert "it came from a different source" in err
    assert "--reingest" in err and "REINGEST=1" in err
    assert lake_state(lake) == before  # the lake is unchanged
    assert not (tmp_path / "r.html").exists()


def test_reingest_replaces_the_sample_with_the_images(sample_lake, tmp_path):
    lake = copy_lake(sample_lake, tmp_path / "lake")
    data = corridor_images(tmp_path / "raw")
    result = pipeline(lake, tmp_path, "--dataset", "corridor", "--data-dir", str(data), "--techniques", "sad",
                      "--reingest")
    assert result.exit_code == 0, result.output
    source, techniques, _ = lake_state(lake)
    assert source == f"images {data / 'corridor'}"
    assert techniques == ["sad"]  # replaced, not added to the sample's ten
    with Engine(lake) as eng:  # the sample's results went with it
        assert eng.query("SELECT count(*) AS n FROM vote_summary WHERE dataset = 'corridor'")["n"][0] == 0
    again = pipeline(lake, tmp_path, "--dataset", "corridor", "--data-dir", str(data), "--techniques", "sad")
    assert again.exit_code == 0, again.output
    assert "reusing it" in again.stderr


def test_missing_techniques_from_the_same_source_stop(tmp_path):
    data = corridor_images(tmp_path / "raw")
    lake = tmp_path / "lake"
    first = pipeline(lake, tmp_path, "--dataset", "corridor", "--data-dir", str(data), "--techniques", "sad")
    assert first.exit_code == 0, first.output
    # the default techniques are hog, cohog and sad: the lake lacks two of them
    result = pipeline(lake, tmp_path, "--dataset", "corridor", "--data-dir", str(data))
    assert "it lacks technique(s) hog, cohog" in error(result)


def test_a_vprbench_tree_after_images_stops_and_a_subset_is_reused(tmp_path):
    tree = corridor_vprbench(tmp_path / "vb")
    lake = tmp_path / "lake"
    first = pipeline(lake, tmp_path, "--dataset", "corridor", "--data-dir", str(tree))
    assert first.exit_code == 0, first.output
    assert lake_state(lake)[1] == ["hog", "netvlad"]
    subset = pipeline(lake, tmp_path, "--dataset", "corridor", "--data-dir", str(tree), "--techniques", "hog")
    assert subset.exit_code == 0 and "reusing it" in subset.stderr
    images = corridor_images(tmp_path / "raw")
    other = pipeline(lake, tmp_path, "--dataset", "corridor", "--data-dir", str(images))
    assert f"from VPR-Bench precomputed matches at {tree} (2 technique(s): hog, netvlad)" in error(other)
    sample = pipeline(lake, tmp_path, "--sample")
    assert "asks for the embedded sample" in error(sample)


def test_data_that_is_not_here_reuses_the_lake_with_a_note(tmp_path):
    tree = corridor_vprbench(tmp_path / "vb")
    lake = tmp_path / "lake"
    assert pipeline(lake, tmp_path, "--dataset", "corridor", "--data-dir", str(tree)).exit_code == 0
    result = pipeline(lake, tmp_path, "--dataset", "corridor", "--data-dir", str(tmp_path / "nowhere"))
    assert result.exit_code == 0, result.output
    assert "is not under" in result.stderr and "reusing it" in result.stderr


def test_sample_and_another_dataset_name_conflict(tmp_path):
    result = pipeline(tmp_path / "lake", tmp_path, "--sample", "--dataset", "spedtest")
    assert "--sample is dataset corridor" in error(result)
    result = pipeline(tmp_path / "lake", tmp_path)
    assert "give --dataset NAME, or --sample" in error(result)


def test_classify_and_mismatch_rules():
    assert classify(SAMPLE_SOURCE, [DESCRIPTOR]) == ("sample", SAMPLE_SOURCE)
    assert classify("images /x/corridor", ["sad from images (...)"]) == ("images", "/x/corridor")
    assert classify("/x/vpr-bench", [DESCRIPTOR, DESCRIPTOR]) == ("vprbench", "/x/vpr-bench")
    assert classify("S.npy", ["similarity matrix from S.npy"]) == ("other", "S.npy")
    have = Provenance("vprbench", "/x/vb", ("hog", "netvlad"))
    assert mismatch(have, Provenance("vprbench", "/x/vb/", ("hog",))) is None  # same place, a subset
    assert mismatch(have, Provenance("vprbench", "/y/vb", ("hog",))) == "it came from a different source"
    assert mismatch(have, Provenance("images", "/x/vb", ("hog",))) == "it came from a different source"
    assert mismatch(have, Provenance("vprbench", "/x/vb", ("cohog", "hog"))) == "it lacks technique(s) cohog"


def test_make_passes_reingest_and_defaults_to_the_sample():
    def dry(*args: str) -> str:
        return subprocess.run(["make", "-n", "-W", "pyproject.toml", "report", *args], cwd=REPO, check=True,
                              capture_output=True, text=True).stdout

    plain = dry()
    assert "pipeline --sample --out reports/corridor.html" in plain and "--reingest" not in plain
    assert "pip install --quiet -e ." in plain and "[test]" not in plain  # runtime dependencies only
    assert "--reingest" in dry("REINGEST=1")
    assert "pipeline --dataset gardens --data-dir data/raw --out reports/gardens.html" in dry("DATASET=gardens")
