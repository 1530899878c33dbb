"""Our extractors against VPR-Bench's own outputs on the same images (Corridor): an ingest of both
into one lake, compared (it lives with the ingest, above the extractors it checks).

`python -m vpr_analytics.ingest.reference_check [--lake DIR]` ingests Corridor's
images with our hog (both presets) and cohog, and VPR-Bench's precomputed HOG and CoHOG
matrices under the ids `vprbench_hog` / `vprbench_cohog`, into one lake, then prints
for each pair: both accuracies, the share of queries with the same top-1 reference and
the Pearson correlation of the two similarity matrices.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import polars as pl

from ..datasets.registry import get_entry
from ..engine import Engine
from ..lake import Lake
from .core import existing_ground_truth, ingest
from .images import ingest_images
from .vprbench import MATCHES_FILE, read_precomputed

PAIRS = (("hog", "vprbench_hog"), ("hog_vprbench", "vprbench_hog"), ("cohog", "vprbench_cohog"))
VPRBENCH_FOLDERS = {"vprbench_hog": "HOG", "vprbench_cohog": "CoHOG"}

COMPARE_SQL = """
WITH pairs AS (SELECT * FROM (VALUES {values}) AS p(ours, theirs)),
acc AS (
    SELECT technique, avg(CAST(correct AS DOUBLE)) AS accuracy FROM outcomes WHERE dataset = $dataset GROUP BY technique
),
same AS (
    SELECT p.ours, p.theirs, avg(CASE WHEN a.top1_ref_id = b.top1_ref_id THEN 1.0 ELSE 0.0 END) AS same_top1
    FROM pairs p
    JOIN outcomes a ON a.dataset = $dataset AND a.technique = p.ours
    JOIN outcomes b ON b.dataset = $dataset AND b.technique = p.theirs AND b.query_id = a.query_id
    GROUP BY p.ours, p.theirs
),
corr AS (
    SELECT p.ours, p.theirs, corr(a.similarity, b.similarity) AS correlation
    FROM pairs p
    JOIN scores a ON a.dataset = $dataset AND a.technique = p.ours
    JOIN scores b ON b.dataset = $dataset AND b.technique = p.theirs AND b.query_id = a.query_id AND b.ref_id = a.ref_id
    GROUP BY p.ours, p.theirs
)
SELECT s.ours, s.theirs, acc_o.accuracy AS our_accuracy, acc_t.accuracy AS their_accuracy,
       acc_o.accuracy - acc_t.accuracy AS difference, s.same_top1, c.correlation
FROM same s
JOIN corr c ON c.ours = s.ours AND c.theirs = s.theirs
JOIN acc acc_o ON acc_o.technique = s.ours
JOIN acc acc_t ON acc_t.technique = s.theirs
ORDER BY s.ours
"""


def compare(lake_root: Path, dataset: str, pairs: tuple[tuple[str, str], ...] = PAIRS) -> pl.DataFrame:
    """One row per (ours, theirs): accuracies, their difference, share of identical top-1, correlation."""
    values = ", ".join(f"($o{i}, $t{i})" for i in range(len(pairs)))
    params: dict[str, str] = {"dataset": dataset}
    for i, (o, t) in enumerate(pairs):
        params[f"o{i}"], params[f"t{i}"] = o, t
    with Engine(lake_root) as eng:
        return eng.query(COMPARE_SQL.format(values=values), params)


def build_corridor_lake(lake: Lake, vprbench_root: Path, *, progress: bool = False) -> None:
    """Corridor with our hog, hog_vprbench, cohog and VPR-Bench's HOG and CoHOG (prefixed ids)."""
    report, _ = ingest_images(lake, get_entry("corridor"), vprbench_root / "datasets",
                              ["hog", "hog_vprbench", "cohog"], progress=progress)
    gt = existing_ground_truth(lake, report.dataset)
    assert gt is not None
    theirs = []
    for tid, folder in VPRBENCH_FOLDERS.items():
        matrix, _, _ = read_precomputed(vprbench_root / "precomputed_matches" / "corridor" / folder / MATCHES_FILE, tid)
        theirs.append(matrix)
    ingest(lake, report.dataset, gt, theirs, source=str(vprbench_root), replace_dataset=False)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lake", type=Path, default=None, help="lake folder (default: a temporary one)")
    parser.add_argument("--vprbench", type=Path, required=True, metavar="ROOT",
                        help="a VPR-Bench tree (datasets/corridor with its images, precomputed_matches/corridor)")
    args = parser.parse_args()
    root = args.lake or Path(tempfile.mkdtemp(prefix="corridor-check-")) / "lake"
    build_corridor_lake(Lake(root), args.vprbench, progress=True)
    with pl.Config(tbl_rows=-1, tbl_cols=-1, float_precision=4, tbl_width_chars=200):
        print(compare(root, "corridor"))


if __name__ == "__main__":
    main()
