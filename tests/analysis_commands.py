"""Every analysis command, as a table, and a lake they can all run on.

`ANALYSES` lists one `vpr` invocation per row (`{a}` and `{b}` are the two datasets of
`build_analysis_lake`). The bit-reproducibility test (tests/test_reproducible.py) runs each
row repeatedly, in fresh processes and with DuckDB threads 1 and 2, and compares the CSV
outputs byte for byte; the recovery test (tests/test_recover.py) runs them to fill every
result table. A command added later is one more line here, e.g.
    ("leaderboard", ["leaderboard", "-d", "{a}"]),
(`--format csv` is appended by the runners).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

DATASETS = ("alpha", "beta")
# named after the thesis's techniques, so the default SwitchFuse units find some of theirs
TECHNIQUES = ("amosnet", "calc", "cohog", "hog", "netvlad")

ANALYSES: list[tuple[str, list[str]]] = [
    # first, so every later command sees the same techniques on every run: a sequence technique
    # of {b} (a rerun replaces it by the same matrix, so the stored results stay)
    ("seqmatch", ["seqmatch", "-d", "{b}", "-t", "hog", "--length", "5", "--velocities", "0.8,1,1.25",
                  "--normalise", "zscore", "--replace"]),
    ("metrics", ["metrics", "-d", "{a}"]),
    ("metrics queries", ["metrics", "-d", "{b}", "--recall-base", "queries"]),
    ("pr-curve", ["pr-curve", "-d", "{a}", "-t", "hog"]),
    ("complementarity", ["complementarity", "-d", "{a}"]),
    ("complementarity bounds", ["complementarity", "bounds", "-d", "{a}", "-d", "{b}"]),
    ("oracle", ["oracle", "-d", "{a}", "--size", "2", "--top", "5"]),
    ("oracle greedy", ["oracle", "-d", "{b}", "--size", "3", "--method", "greedy"]),
    ("mcnemar", ["mcnemar", "-d", "{a}"]),
    ("evidence", ["evidence", "-d", "{a}", "-t", "netvlad"]),
    ("evidence folds", ["evidence", "-d", "{b}", "-t", "cohog", "--folds", "4", "--likelihood", "thesis",
                        "--evidence", "margin"]),
    ("switchhit", ["switchhit", "-d", "{a}", "-t", "netvlad,amosnet,cohog"]),
    ("switchhit decisions", ["switchhit", "-d", "{a}", "-t", "hog,calc,netvlad", "--decisions"]),
    ("switchhit compare", ["switchhit", "-d", "{b}", "-t", "cohog,netvlad,hog", "--compare"]),
    ("switchhit pr-curve", ["switchhit", "-d", "{b}", "-t", "calc,hog", "--pr-curve", "--ranking", "dataset"]),
    ("switchhit all-combinations", ["switchhit", "-d", "{a}", "--all-combinations", "3"]),
    ("switchhit isotonic", ["switchhit", "-d", "{a}", "-t", "netvlad,amosnet,cohog", "--calibration", "isotonic",
                            "--evidence", "zscore"]),
    ("confidence", ["confidence", "-d", "{a}"]),
    ("confidence bins", ["confidence", "-d", "{b}", "-t", "hog,cohog", "--calibration", "bins",
                         "--estimator", "ratio"]),
    ("select", ["select", "-d", "{a}", "-t", "netvlad,amosnet,cohog"]),
    ("select cascade auto", ["select", "-d", "{b}", "-t", "cohog,netvlad,hog", "--mode", "cascade",
                             "--estimator", "auto"]),
    ("select all-combinations", ["select", "-d", "{a}", "--all-combinations", "2"]),
    ("fuse", ["fuse", "-d", "{a}", "-t", "hog,cohog,netvlad"]),
    ("fuse all", ["fuse", "-d", "{b}"]),
    ("switchfuse", ["switchfuse", "-d", "{a}"]),
    ("switchfuse decisions", ["switchfuse", "-d", "{b}", "--decisions"]),
    ("switchfuse rescue", ["switchfuse", "-d", "{a}", "--rescue", "--unit-order", "sequential"]),
    ("vote", ["vote", "-d", "{a}", "--scheme", "all"]),
    ("vote decisions", ["vote", "-d", "{b}", "--scheme", "all", "--decisions"]),
    ("vote significance", ["vote", "-d", "{a}", "--scheme", "plurality,borda,condorcet", "--significance"]),
    ("switchfuse compare", ["switchfuse", "-d", "{b}", "--compare"]),
    ("metrics sweep", ["metrics", "-d", "{a}", "--sweep", "tolerance=0,1,2"]),
    ("recommend", ["recommend", "-d", "{a}"]),
    ("recommend transfer", ["recommend", "-d", "{b}", "--train-dataset", "{a}", "--max-cost", "3"]),
    ("leaderboard", ["leaderboard", "-d", "{a}"]),
    ("seqmatch sweep", ["seqmatch", "-d", "{a}", "-t", "calc,netvlad", "--length", "1,5,9", "--sweep"]),
]


def argv_of(row: list[str]) -> list[str]:
    return [a.format(a=DATASETS[0], b=DATASETS[1]) for a in row] + ["--format", "csv"]


def build_analysis_lake(root: Path, n_queries: int = 90, n_refs: int = 120):
    """Two datasets of frame-aligned synthetic matrices: each technique sees the right place
    with its own reliability, so the ensembles have something to combine."""
    from vpr_analytics.ingest.core import TechniqueMatrix, ingest
    from vpr_analytics.ingest.ground_truth import GroundTruth
    from vpr_analytics.lake import Lake

    lake = Lake(root)
    rng = np.random.default_rng(14)
    for k, dataset in enumerate(DATASETS):
        q, r = n_queries + 10 * k, n_refs
        gt = GroundTruth.tolerance(q, r, 2)
        truth = np.arange(q)  # tolerance GT: ref ids within 2 of the query id
        mats = []
        for i, tech in enumerate(TECHNIQUES):
            sim = rng.random((q, r))
            seen = rng.random(q) < 0.35 + 0.1 * i
            sim[np.arange(q)[seen], truth[seen]] += 0.6 + 0.05 * i
            mats.append(TechniqueMatrix(tech, sim.astype(np.float32), "synthetic", "test matrix"))
        ingest(lake, dataset, gt, mats, source="synthetic")
    return lake
