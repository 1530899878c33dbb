"""The embedded sample: small, licensed, offline, and the same lake as ingesting the VPR-Bench tree."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from click.testing import CliRunner
from conftest import VPRBENCH, require_shared

from vpr_analytics.cli.main import cli
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError
from vpr_analytics.ingest.sample import read_sample, sample_path, sample_techniques
from vpr_analytics.ingest.vprbench import ingest_vprbench
from vpr_analytics.lake import Lake

REPO = Path(__file__).resolve().parents[1]
TECHNIQUES = ["alexnet_vpr", "amosnet", "ap-gem-r101", "calc", "cohog", "densevlad", "hog", "hybridnet", "netvlad",
              "regionvlad"]
# table -> the columns that must be identical, and the order that makes the comparison exact
SAME = {
    "scores": ("technique, query_id, ref_id, similarity", "technique, query_id, ref_id"),
    "score_stats": ("*", "technique, query_id"),
    "outcomes": ("*", "technique, query_id"),
    "ground_truth": ("*", "query_id, ref_id"),
    "datasets": ("dataset, n_queries, n_refs, gt_kind", "dataset"),
    "techniques": ("dataset, technique, descriptor, encode_seconds, match_seconds, params, top_k", "technique"),
}


def table(lake: Path, name: str) -> pl.DataFrame:
    cols, order = SAME[name]
    with Engine(lake) as eng:
        return eng.query(f"SELECT {cols} FROM {name} WHERE dataset = 'corridor' ORDER BY {order}")


def ingest_sample_cli(lake: Path, *args: str):
    result = CliRunner().invoke(cli, ["--lake", str(lake), "ingest", "sample", *args])
    assert result.exit_code == 0, (result.output, result.exception)
    return result


def test_the_sample_is_small_plain_and_licensed():
    path = sample_path()
    assert path.is_file() and path.stat().st_size < 2_000_000
    with np.load(path, allow_pickle=False) as z:  # plain arrays: no pickle needed to read it
        assert z["similarity"].dtype == np.float32 and z["similarity"].shape == (10, 111, 111)
    licence = (path.parent / "LICENSE").read_text()
    assert licence.startswith("MIT License") and "Mubariz Zaffar" in licence
    readme = " ".join((path.parent / "README.md").read_text().split())
    assert "VPR-Bench" in readme and "Milford" in readme and "International Journal of Computer Vision" in readme
    assert sample_techniques() == TECHNIQUES


def test_vpr_ingest_sample_needs_nothing_beside_the_package(tmp_path):
    result = ingest_sample_cli(tmp_path / "lake")
    assert "ingested dataset corridor: 111 queries x 111 refs, 10 technique(s)" in result.output
    assert "cite VPR-Bench" in result.stderr
    with Engine(tmp_path / "lake") as eng:
        acc = eng.query("SELECT technique, avg(correct::INT) AS a FROM outcomes GROUP BY ALL ORDER BY technique")
        assert eng.query("SELECT count(*) AS n FROM ground_truth")["n"][0] == 549
    assert acc["technique"].to_list() == TECHNIQUES
    # VPR-Bench's published Corridor accuracy of HybridNet, the best of the ten: 100 of 111
    assert acc.filter(pl.col("technique") == "hybridnet")["a"][0] == pytest.approx(100 / 111)


def test_ingesting_the_sample_again_replaces_it(tmp_path):
    ingest_sample_cli(tmp_path / "lake")
    ingest_sample_cli(tmp_path / "lake", "--top-k", "5")
    with Engine(tmp_path / "lake") as eng:
        assert eng.query("SELECT count(*) AS n FROM scores")["n"][0] == 10 * 111 * 5
        assert eng.query("SELECT count(*) AS n FROM outcomes")["n"][0] == 10 * 111


def test_the_sample_gives_the_same_lake_as_the_vprbench_tree(tmp_path):
    require_shared(VPRBENCH)
    ingest_sample_cli(tmp_path / "sample")
    ingest_vprbench(Lake(tmp_path / "tree"), VPRBENCH, "corridor")
    for name in SAME:
        ours, theirs = table(tmp_path / "sample", name), table(tmp_path / "tree", name)
        assert ours.height > 0, name
        assert ours.equals(theirs), name


def test_the_build_script_reproduces_the_committed_sample():
    require_shared(VPRBENCH)
    done = subprocess.run([sys.executable, str(REPO / "tools" / "build_sample.py"), "--vprbench", str(VPRBENCH),
                           "--check"], capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "up to date" in done.stdout


@pytest.mark.parametrize("content", [b"", b"not a zip", b"PK\x03\x04broken"])
def test_a_damaged_sample_is_one_clear_error(tmp_path, content):
    bad = tmp_path / "sample.npz"
    bad.write_bytes(content)
    with pytest.raises(VprError, match=r"sample\.npz: cannot read the embedded sample"):
        read_sample(bad)


def test_a_sample_missing_an_array_is_refused(tmp_path):
    bad = tmp_path / "sample.npz"
    np.savez(bad, folders=np.asarray(["HOG"]))
    with pytest.raises(VprError, match="not a vpr_analytics sample"):
        read_sample(bad)
