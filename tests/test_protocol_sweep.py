"""Protocol sweeps (docs/methods.md §11): `vpr metrics --sweep tolerance=...|radius=...` from the stored
top-5 lists against a numpy oracle, against R@1 of datasets ingested with --gt-tolerance n (random,
Corridor, Nordland), under top-K storage, the result table, the report chart and the pipeline step."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from click.testing import CliRunner
from conftest import NORDLAND, build_lake, require_shared
from hypothesis import given, settings
from hypothesis import strategies as st
from lake_helpers import rewrite_in_step
from reference import metrics as metrics_ref
from reference import protocol as ref

from vpr_analytics.analytics.metrics import technique_metrics
from vpr_analytics.analytics.protocol import parse_sweep, protocol_sweep
from vpr_analytics.cli.main import cli
from vpr_analytics.display import describe_protocol
from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError
from vpr_analytics.ingest.core import TechniqueMatrix, ingest
from vpr_analytics.ingest.ground_truth import GroundTruth
from vpr_analytics.ingest.positions import Positions, positions_table
from vpr_analytics.ingest.protocol import Protocol
from vpr_analytics.lake import Lake


def run(lake: Lake | Path, *args):
    root = lake.root if isinstance(lake, Lake) else lake  # (a Path's .root is "/")
    return CliRunner().invoke(cli, ["--lake", str(root), *[str(a) for a in args]])


def test_parse_sweep():
    assert parse_sweep("tolerance=0,1,2,5,10") == ("tolerance", [0.0, 1.0, 2.0, 5.0, 10.0])
    assert parse_sweep("radius=50, 5,25,5") == ("radius", [5.0, 25.0, 50.0])
    assert parse_sweep("tolerance")[1] == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 10.0]
    for bad, problem in (("frames=1", "expected tolerance=N"), ("tolerance=1.5", "must be an integer"),
                         ("radius=-1", ">= 0"), ("radius=x", "is not a number"), ("radius=,", "no values")):
        with pytest.raises(VprError, match=problem):
            parse_sweep(bad)


def test_hand_worked_tolerance_sweep(make_lake):
    # 4 queries, 7 refs, frame-aligned ids; ranked lists (similarity desc, ties to the lowest id), top 5:
    # q0: r0 (0.9), ...                          -> top-1 gap 0
    # q1: r3 .9, r5 .6, r2 .5, r4 .4, r0 .3      -> top-1 gap 2, best gap in the list 1 (r2, r0); r1 is 7th
    # q2: r0 = r1 (.7, tie: r0 first), r2 .1, r3, r4 (0, ties by id) -> top-1 gap 2, best 0 (r2)
    # q3: r0 .8, r1 .3, r2 .2, r3 .1, r4 0       -> top-1 gap 3, best 0 (r3)
    sim = np.array([[0.9, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0],
                    [0.3, 0.0, 0.5, 0.9, 0.4, 0.6, 0.2],
                    [0.7, 0.7, 0.1, 0.0, 0.0, 0.0, 0.0],
                    [0.8, 0.3, 0.2, 0.1, 0.0, 0.0, 0.0]])
    lake = make_lake("seq", {"a": sim}, GroundTruth.tolerance(4, 7, 1))
    with Engine(lake.root) as eng:
        got = protocol_sweep(eng, "seq", "tolerance", [0, 1, 2, 3])
    # R@1: n=0: {q0} 1/4; n=1: 1/4; n=2: {q0, q1, q2} 3/4; n=3: 4/4. R@5: n=0: {q0, q2, q3} 3/4; n>=1: 4/4
    assert got["r_at_1"].to_list() == [0.25, 0.25, 0.75, 1.0]
    assert got["r_at_5"].to_list() == [0.75, 1.0, 1.0, 1.0]
    assert got["n_queries"].to_list() == [4] * 4


@settings(max_examples=15, deadline=None)
@given(n_q=st.integers(1, 7), n_r=st.integers(1, 9), seed=st.integers(0, 2**31 - 1))
def test_tolerance_sweep_matches_numpy(n_q, n_r, seed, tmp_path_factory):
    rng = np.random.default_rng(seed)
    sims = {"a": rng.integers(0, 4, (n_q, n_r)).astype(np.float32),  # many ties
            "b": rng.normal(size=(n_q, n_r)).astype(np.float32)}
    lake = build_lake(tmp_path_factory.mktemp("sweep") / "lake", "seq", sims, GroundTruth.tolerance(n_q, n_r, 1))
    values = [0, 1, 2, 3]
    with Engine(lake.root) as eng:
        got = protocol_sweep(eng, "seq", "tolerance", values)
    for t, sim in sims.items():
        rows = got.filter(pl.col("technique") == t).sort("value")
        want = ref.sweep(sim, ref.frame_gap(n_q, n_r), values)
        np.testing.assert_allclose(rows.select("r_at_1", "r_at_5").to_numpy(), np.array(want), rtol=0, atol=1e-12)
        # and the oracle of R@N under the GT "same index +- n" (what --gt-tolerance n ingests)
        for n, (r1, r5) in zip(values, want, strict=True):
            lists = GroundTruth.tolerance(n_q, n_r, n).lists()
            assert (r1, r5) == pytest.approx((metrics_ref.recall_at_n(sim, lists, 1), metrics_ref.recall_at_n(sim, lists, 5)))


@settings(max_examples=5, deadline=None)
@given(n_q=st.integers(2, 6), n_r=st.integers(2, 8), seed=st.integers(0, 2**31 - 1))
def test_tolerance_sweep_equals_gt_tolerance_ingests(n_q, n_r, seed, tmp_path_factory):
    rng = np.random.default_rng(seed)
    sims = {"a": rng.integers(0, 4, (n_q, n_r)).astype(np.float32), "b": rng.normal(size=(n_q, n_r))}
    root = tmp_path_factory.mktemp("sweep")
    lake = build_lake(root / "aligned", "seq", sims, GroundTruth.tolerance(n_q, n_r, 1))
    with Engine(lake.root) as eng:
        got = protocol_sweep(eng, "seq", "tolerance", [0, 1, 2, 3])
    # the sweep's row n equals R@1 (and R@5) of the same matrices ingested with GT "same index +- n"
    for n in range(4):
        other = build_lake(root / f"t{n}", "seq", sims, GroundTruth.tolerance(n_q, n_r, n))
        with Engine(other.root) as eng, warnings.catch_warnings():
            warnings.simplefilter("ignore")  # PR metrics of a matrix with no correct query are NaN
            metrics = technique_metrics(eng, "seq").sort("technique")
        rows = got.filter(pl.col("value") == n).sort("technique")
        assert rows["r_at_1"].to_list() == metrics["accuracy"].to_list()
        assert rows["r_at_5"].to_list() == metrics["r_at_5"].to_list()


@settings(max_examples=12, deadline=None)
@given(n_q=st.integers(1, 6), n_r=st.integers(1, 8), seed=st.integers(0, 2**31 - 1))
def test_radius_sweep_matches_numpy(n_q, n_r, seed, tmp_path_factory):
    rng = np.random.default_rng(seed)
    sim = rng.integers(0, 3, (n_q, n_r)).astype(np.float32)
    qxy = rng.integers(0, 40, (n_q, 2)).astype(np.float64) + 4_000_000.0  # UTM-sized coordinates
    rxy = rng.integers(0, 40, (n_r, 2)).astype(np.float64) + 4_000_000.0
    q = Positions("query", qxy[:, 0].copy(), qxy[:, 1].copy(), None, "t")
    r = Positions("ref", rxy[:, 0].copy(), rxy[:, 1].copy(), None, "t")
    lake = Lake(tmp_path_factory.mktemp("radius") / "lake")
    gt = GroundTruth.from_lists([[] for _ in range(n_q)], n_r, kind="test", source="test")
    ingest(lake, "geo", gt, [TechniqueMatrix("a", sim, "t", "t")], source="t", protocol=Protocol(gt_radius=25.0),
           positions=positions_table("geo", q, r))
    radii = [0.0, 5.0, 10.0, 25.0]
    with Engine(lake.root) as eng:
        got = protocol_sweep(eng, "geo", "radius", radii)
    want = ref.sweep(sim, ref.squared_distance(qxy, rxy), [x * x for x in radii])
    np.testing.assert_allclose(got.select("r_at_1", "r_at_5").to_numpy(), np.array(want), rtol=0, atol=1e-12)


def test_top_k_storage(tmp_path):
    rng = np.random.default_rng(3)
    sim = rng.normal(size=(12, 20)).astype(np.float32)
    gt = GroundTruth.tolerance(12, 20, 2)
    full, top5, top3 = Lake(tmp_path / "full"), Lake(tmp_path / "k5"), Lake(tmp_path / "k3")
    for lake, k in ((full, None), (top5, 5), (top3, 3)):
        ingest(lake, "seq", gt, [TechniqueMatrix("a", sim, "t", "t")], source="t", top_k=k)
    with Engine(full.root) as a, Engine(top5.root) as b:
        assert protocol_sweep(a, "seq", "tolerance", [0, 2, 5]).equals(protocol_sweep(b, "seq", "tolerance", [0, 2, 5]))
    res = run(top3, "metrics", "-d", "seq", "--sweep", "tolerance=0,1")
    assert res.exit_code == 1
    assert "the sweep needs each query's 5 best refs, but a (--top-k 3) kept fewer" in str(res.exception)


def test_cli_table_report_and_pipeline(tmp_path, make_lake):
    rng = np.random.default_rng(7)
    sims = {"a": rng.normal(size=(30, 30)).astype(np.float32), "b": rng.normal(size=(30, 30)).astype(np.float32)}
    for s in sims.values():
        s[np.arange(30), np.arange(30)] += 1.5  # mostly right, at tolerance 0
    lake = make_lake("seq", sims, GroundTruth.tolerance(30, 30, 2))
    res = run(lake, "metrics", "-d", "seq", "--sweep", "tolerance=0,1,2,5,10", "-t", "b", "--format", "csv")
    assert res.exit_code == 0, res.output
    lines = res.output.strip().splitlines()
    assert lines[0] == "technique,tolerance,r_at_1,r_at_5" and len(lines) == 6
    assert [line.split(",")[1] for line in lines[1:]] == ["0", "1", "2", "5", "10"]
    with Engine(lake.root) as eng:
        stored = eng.query("SELECT technique, protocol, value, r_at_1 FROM protocol_sweep ORDER BY technique, value")
        metrics = technique_metrics(eng, "seq")
        ds = eng.query("SELECT * FROM datasets").to_dicts()[0]
    assert stored.height == 10 and set(stored["protocol"]) == {"tolerance"}  # every technique is stored
    at2 = stored.filter(pl.col("value") == 2).sort("technique")["r_at_1"].to_list()
    assert at2 == pytest.approx(metrics.sort("technique")["accuracy"].to_list())
    assert describe_protocol(ds) == "tolerance, hard, same index +-2, frame-aligned"
    res = run(lake, "datasets", "--format", "csv")
    head, row = res.output.strip().splitlines()[:2]
    assert head.startswith("dataset,name,n_queries,n_refs,gt_kind,gt_variant,gt_tolerance,gt_radius,frame_aligned,")
    assert row.startswith("seq,seq,30,30,tolerance,hard,2,,true,")
    res = run(lake, "metrics", "-d", "seq", "--sweep", "radius=10")
    assert res.exit_code == 1 and "dataset seq has no stored positions" in str(res.exception)
    # the report draws "R@1 against tolerance" from the stored sweep
    out = tmp_path / "r.html"
    res = run(lake, "report", "-d", "seq", "--out", out)
    assert res.exit_code == 0, res.output
    page = out.read_text()
    assert "R@1 against tolerance on seq" in page and "data-name='r1-vs-tolerance'" in page
    assert "GT: tolerance, hard, same index +-2, frame-aligned" in page
    res = run(lake, "chart", "r1-vs-radius", "-d", "seq", "--out", tmp_path / "c.html")
    assert res.exit_code == 1 and "has no inputs in the lake" in str(res.exception)


def test_pipeline_runs_the_supported_sweeps(tmp_path):
    from vpr_analytics.pipeline import analysis_steps

    rng = np.random.default_rng(1)
    sims = {"a": rng.normal(size=(8, 8)), "b": rng.normal(size=(8, 8))}
    aligned = build_lake(tmp_path / "a", "seq", sims, GroundTruth.tolerance(8, 8, 1))
    names = [s.name for s in analysis_steps(aligned.root, "seq", ["a", "b"], None)]
    assert "sweep tolerance" in names and "sweep radius" not in names
    other = build_lake(tmp_path / "b", "seq", sims, [[(q * 3) % 8] for q in range(8)])
    assert not any(n.startswith("sweep") for n in (s.name for s in analysis_steps(other.root, "seq", ["a", "b"], None)))


@pytest.mark.slow
def test_corridor_sweep_equals_gt_tolerance_ingests(real_lake, tmp_path):
    # VPR-Bench's Corridor GT is exactly "same frame +-2": detected at ingest, so the dataset sweeps
    with Engine(real_lake.root) as eng:
        row = eng.query("SELECT gt_tolerance, frame_aligned FROM datasets WHERE dataset = 'corridor'").rows()
        sweep = protocol_sweep(eng, "corridor", "tolerance", [0, 1, 2, 3])
        scores = eng.query("SELECT technique, query_id, ref_id, similarity FROM scores WHERE dataset = 'corridor'")
    assert row == [(2, True)]
    matrices = {}
    for (t,), part in scores.group_by(["technique"]):
        m = np.empty((111, 111), np.float32)
        m[part["query_id"].to_numpy(), part["ref_id"].to_numpy()] = part["similarity"].to_numpy()
        matrices[t] = m
    assert len(matrices) == 10
    for n in range(4):
        lake = build_lake(tmp_path / f"t{n}", "corridor", matrices, GroundTruth.tolerance(111, 111, n))
        with Engine(lake.root) as eng:
            metrics = technique_metrics(eng, "corridor").sort("technique")
        rows = sweep.filter(pl.col("value") == n).sort("technique")
        assert rows["technique"].to_list() == metrics["technique"].to_list()
        assert rows["r_at_1"].to_list() == pytest.approx(metrics["accuracy"].to_list(), abs=0), n
        assert rows["r_at_5"].to_list() == pytest.approx(metrics["r_at_5"].to_list(), abs=0), n


@pytest.mark.slow
def test_nordland_sweep_equals_gt_tolerance_ingests(tmp_path):
    # the first 300 frames of each season, described with sad by `vpr ingest images` (registry GT +-2)
    require_shared(NORDLAND)
    n = 300
    for season in ("summer", "winter"):
        (tmp_path / "raw" / "nordland" / season).mkdir(parents=True)
        for i in range(n):
            name = f"images-{10 * (i + 1):05d}.png"
            (tmp_path / "raw" / "nordland" / season / name).symlink_to(NORDLAND / season / name)
    lake = tmp_path / "lake"
    res = run(lake, "ingest", "images", "-d", "nordland", "--data-dir", tmp_path / "raw", "-t", "sad", "--quiet")
    assert res.exit_code == 0, (res.output, res.exception)
    res = run(lake, "metrics", "-d", "nordland", "--sweep", "tolerance=0,1,2,3", "--format", "csv")
    assert res.exit_code == 0, res.output
    sweep = [line.split(",") for line in res.output.strip().splitlines()[1:]]
    with Engine(lake) as eng:
        scores = eng.query("SELECT query_id, ref_id, similarity FROM scores WHERE dataset = 'nordland'")
    sim = np.empty((n, n), np.float32)
    sim[scores["query_id"].to_numpy(), scores["ref_id"].to_numpy()] = scores["similarity"].to_numpy()
    np.save(tmp_path / "sad.npy", sim)
    for tol in range(4):
        res = run(lake, "ingest", "matrix", tmp_path / "sad.npy", "-d", f"nordland_t{tol}", "-t", "sad",
                  "--gt-tolerance", tol)
        assert res.exit_code == 0, res.output
        with Engine(lake) as eng:
            metrics = technique_metrics(eng, f"nordland_t{tol}")
        assert sweep[tol][:2] == ["sad", str(tol)]
        assert float(sweep[tol][2]) == metrics["accuracy"][0] and float(sweep[tol][3]) == metrics["r_at_5"][0]


def test_refuses_datasets_ingested_before_the_protocol_columns(tmp_path):
    # a datasets row without the protocol columns reads them as NULL
    lake = build_lake(tmp_path / "lake", "seq", {"a": np.eye(3)}, GroundTruth.tolerance(3, 3, 0))
    import pyarrow.parquet as pq

    from vpr_analytics.lake import Manifest

    manifest = Manifest.read(lake.root)
    (file,) = manifest.table_files("datasets")
    table = pq.read_table(lake.root / file)
    rewrite_in_step(lake.root, file, table.drop_columns(["gt_variant", "gt_tolerance", "gt_radius", "frame_aligned"]))
    Path(lake.root / "lake.duckdb").unlink(missing_ok=True)
    with Engine(lake.root) as eng:
        with pytest.raises(VprError, match="was ingested before datasets recorded their GT protocol"):
            protocol_sweep(eng, "seq", "tolerance", [0])


@settings(max_examples=60, deadline=None)
@given(n_q=st.integers(1, 9), n_r=st.integers(1, 9), n=st.integers(0, 10), drop=st.integers(-1, 30),
       extra=st.tuples(st.integers(0, 8), st.integers(0, 8)))
def test_detect_tolerance(n_q, n_r, n, drop, extra):
    from vpr_analytics.ingest.protocol import detect_tolerance

    rule = GroundTruth.tolerance(n_q, n_r, n)
    if rule.query_ids.size:
        # the rule's own pairs give its n (or the n the pairs reach when the band is clipped everywhere)
        found = detect_tolerance(rule)
        assert found is not None and GroundTruth.tolerance(n_q, n_r, found).same_pairs(rule)
    q, r = rule.query_ids.astype(int).tolist(), rule.ref_ids.astype(int).tolist()
    if 0 <= drop < len(q):  # one pair missing: no longer a tolerance GT unless it is one for another n
        del q[drop], r[drop]
    elif extra[0] < n_q and extra[1] < n_r:
        q.append(extra[0])
        r.append(extra[1])
    gt = GroundTruth.from_pairs(np.array(q, int), np.array(r, int), n_q, n_r, kind="t", source="t")
    found = detect_tolerance(gt)
    expected = next((k for k in range(max(n_q, n_r) + 1)
                     if gt.query_ids.size and GroundTruth.tolerance(n_q, n_r, k).same_pairs(gt)), None)
    assert (found is None) == (expected is None)
    if found is not None:
        assert GroundTruth.tolerance(n_q, n_r, found).same_pairs(gt)
