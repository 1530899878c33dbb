"""Our hog (both presets) and cohog against VPR-Bench's own outputs on the same Corridor images.

Targets (issue 7): cohog and hog_vprbench within 2 accuracy points of VPR-Bench's, with at
least 90 % (cohog) / 80 % (hog, whose similarities have many near-ties) identical top-1.
The thesis-parameter hog (scikit-image) is a different descriptor: only reported loosely.
"""

from __future__ import annotations

import pytest

from tests.conftest import VPRBENCH, require_shared
from vpr_analytics.ingest.reference_check import build_corridor_lake, compare
from vpr_analytics.lake import Lake


@pytest.fixture(scope="module")
def comparison(tmp_path_factory):
    require_shared(VPRBENCH / "datasets" / "corridor" / "query")
    lake = Lake(tmp_path_factory.mktemp("corridor") / "lake")
    build_corridor_lake(lake, VPRBENCH)
    return {row["ours"]: row for row in compare(lake.root, "corridor").to_dicts()}


@pytest.mark.slow
@pytest.mark.parametrize(("ours", "min_same_top1"), [("cohog", 0.90), ("hog_vprbench", 0.80)])
def test_reimplementations_match_vprbench(comparison, ours, min_same_top1):
    row = comparison[ours]
    assert abs(row["difference"]) <= 0.02, row
    assert row["same_top1"] >= min_same_top1, row
    assert row["correlation"] >= 0.99, row


@pytest.mark.slow
def test_thesis_hog_is_a_related_but_different_descriptor(comparison):
    row = comparison["hog"]
    # measured: 55.9 % vs VPR-Bench's 47.7 %, 43 % same top-1, correlation 0.85
    assert row["their_accuracy"] == comparison["hog_vprbench"]["their_accuracy"]
    assert 0.7 <= row["correlation"] < 0.99, row
