"""SwitchFuse with the default units on real SPEDTEST and Corridor (../shared), its fused matches
checked against an independent numpy computation from VPR-Bench's raw matrices."""

from __future__ import annotations

import csv
import io

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import VPRBENCH

from vpr_analytics.cli.main import cli
from vpr_analytics.ingest.safe_pickle import load_npy
from vpr_analytics.slug import slugify

pytestmark = pytest.mark.slow
DATASETS = {"spedtest": "SPEDTEST", "corridor": "corridor"}
THESIS_8 = {"alexnet_vpr", "amosnet", "calc", "cohog", "hog", "hybridnet", "netvlad", "regionvlad"}


def _raw_matrices(folder: str) -> dict[str, np.ndarray]:
    root = VPRBENCH / "precomputed_matches" / folder
    return {slugify(p.name): np.asarray(load_npy(p / "precomputed_data_corrected.npy")[3], dtype=np.float32)
            for p in sorted(root.iterdir()) if (p / "precomputed_data_corrected.npy").is_file()}


def _raw_gt(folder: str) -> dict[int, set[int]]:
    gt = load_npy(VPRBENCH / "datasets" / folder / "ground_truth_new.npy")
    return {int(q): {int(r) for r in np.atleast_1d(refs)} for q, refs in gt}


def _csv(runner: CliRunner, lake, *args: str) -> list[dict[str, str]]:
    res = runner.invoke(cli, ["--lake", str(lake.root), "switchfuse", *args, "--format", "csv"])
    assert res.exit_code == 0, res.output
    return list(csv.DictReader(io.StringIO(res.stdout)))


@pytest.mark.parametrize("dataset", sorted(DATASETS))
def test_switchfuse_default_units_on_real_data(real_lake, dataset):
    runner = CliRunner()
    summary = _csv(runner, real_lake, "--dataset", dataset)
    systems = [r["system"] for r in summary]
    assert systems == ["switchfuse", "switchhit_seasonal", "switchhit_illumination", "switchhit_day_night",
                       "switchhit_union", "mpf", "fuse_all", *sorted(THESIS_8)]
    n = {"spedtest": 607, "corridor": 111}[dataset]
    for row in summary:
        assert 0 <= int(row["n_correct"]) <= n
        assert float(row["accuracy"]) == pytest.approx(int(row["n_correct"]) / n)

    decisions = _csv(runner, real_lake, "--dataset", dataset, "--decisions")
    assert len(decisions) == n
    assert list(decisions[0]) == ["query_id", "fold", "seasonal", "illumination", "day_night", "fused_ref_id",
                                  "fused_score", "correct"]
    # fused matches are what the thesis's normalisation gives on the raw matrices (plain float sums here)
    raw, gt = _raw_matrices(DATASETS[dataset]), _raw_gt(DATASETS[dataset])
    listed = [int(r["query_id"]) for r in _csv(runner, real_lake, "--dataset", dataset, "--rescue", "--list")][:3]
    for q in sorted({0, 1, n // 3, n // 2, n - 1, *listed}):
        row = decisions[q]
        assert int(row["query_id"]) == q
        chosen = sorted({row["seasonal"], row["illumination"], row["day_night"]})
        total = np.zeros(raw[chosen[0]].shape[1])
        for t in chosen:
            d = raw[t][q].astype(np.float64)
            total += np.maximum((d - d.min()) / (d.max() - d.min()) - 0.001, 0.001) if d.max() > d.min() else 0.001
        assert int(row["fused_ref_id"]) == int(np.argmax(total)), (q, chosen)
        assert float(row["fused_score"]) == pytest.approx(total.max() / len(chosen), abs=1e-9)
        assert (row["correct"] == "true") == (int(np.argmax(total)) in gt[q])

    fuse_all = next(r for r in summary if r["system"] == "fuse_all")
    res = runner.invoke(cli, ["--lake", str(real_lake.root), "fuse", "--dataset", dataset, "--techniques",
                              ",".join(sorted(THESIS_8)), "--format", "csv"])
    assert res.exit_code == 0, res.output
    fuse = next(csv.DictReader(io.StringIO(res.stdout)))
    assert (fuse["system"], fuse["n_correct"]) == ("fuse", fuse_all["n_correct"])
