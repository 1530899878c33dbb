"""The lake: schema checks on write, atomic replace, untouched lake on failure, views."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from lake_helpers import rewrite_in_step

from vpr_analytics.engine import Engine
from vpr_analytics.errors import VprError
from vpr_analytics.ingest.core import TechniqueMatrix, ingest
from vpr_analytics.ingest.ground_truth import GroundTruth
from vpr_analytics.lake import Lake, partition_path
from vpr_analytics.schema import schema
from vpr_analytics.slug import slugify


def snapshot(root: Path) -> dict[str, str]:
    """Every file under the lake (bar the lock) with the hash of its content."""
    return {
        str(p.relative_to(root)): hashlib.sha1(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*")) if p.is_file() and p.name != ".lock"
    }


def test_slugs():
    assert slugify("SPEDTEST") == "spedtest"
    assert slugify("AlexNet_VPR") == "alexnet_vpr"
    assert slugify("ap-gem-r101") == "ap-gem-r101"
    assert slugify("a b/c;'d") == "a_b_c__d"
    with pytest.raises(VprError):
        slugify("..")
    with pytest.raises(VprError):
        slugify("")


def test_partition_names_cannot_escape():
    with pytest.raises(VprError):
        partition_path(schema("scores"), {"dataset": ".."})
    with pytest.raises(VprError):
        partition_path(schema("scores"), {"technique": "x"})  # not a prefix
    assert partition_path(schema("scores"), {"dataset": "d", "technique": "t"}) == Path("scores/dataset=d/technique=t")


def test_ingest_round_trip(make_lake):
    sim = np.array([[0.1, 0.9, 0.5], [0.7, 0.7, 0.2]], dtype=np.float32)
    lake = make_lake("Tiny", {"A": sim}, [[1], [2]])
    with Engine(lake.root) as eng:
        scores = eng.query("SELECT query_id, ref_id, similarity FROM scores ORDER BY query_id, ref_id")
        assert scores["similarity"].to_list() == pytest.approx(sim.reshape(-1).tolist())
        meta = eng.query("SELECT dataset, n_queries, n_refs FROM datasets").row(0)
        assert meta == ("tiny", 2, 3)
        out = eng.query("SELECT query_id, top1_ref_id, top2_score, correct FROM outcomes ORDER BY query_id").rows()
    # query 0: argmax 1 (correct), runner-up 0.5; query 1: tie 0.7/0.7 -> lowest id 0, runner-up 0.7
    assert out[0][:2] == (0, 1) and out[0][2] == pytest.approx(0.5) and out[0][3] is True
    assert out[1][:2] == (1, 0) and out[1][2] == pytest.approx(0.7) and out[1][3] is False


def test_reingest_replaces_and_failed_ingest_leaves_lake_unchanged(make_lake):
    gt = [[0], [1]]
    lake = make_lake("d", {"a": np.eye(2), "b": np.eye(2)}, gt)
    before = snapshot(lake.root)
    bad = np.array([[0.0, np.nan], [1.0, 0.0]])
    with pytest.raises(VprError, match="NaN or infinite"):
        ingest(lake, "d", GroundTruth.from_lists(gt, 2, kind="t", source="t"),
               [TechniqueMatrix("a", bad, "bad.npy", "x")], source="t")
    with pytest.raises(VprError, match="2 x 3 but the ground truth has 2 queries and 2 references"):
        ingest(lake, "d", GroundTruth.from_lists(gt, 2, kind="t", source="t"),
               [TechniqueMatrix("a", np.zeros((2, 3)), "wide.npy", "x")], source="t")
    assert snapshot(lake.root) == before
    assert not any((lake.root / ".staging").glob("*")) if (lake.root / ".staging").exists() else True
    # a whole-dataset re-ingest drops technique b
    ingest(lake, "d", GroundTruth.from_lists(gt, 2, kind="t", source="t"),
           [TechniqueMatrix("a", np.eye(2)[::-1], "flip", "x")], source="t")
    assert lake.partition_values("scores", "technique", dataset="d") == ["a"]
    with Engine(lake.root) as eng:
        assert eng.query("SELECT sum(correct::INT) AS n FROM outcomes")["n"][0] == 0


def test_adding_a_technique_keeps_the_others_and_refuses_other_gt(make_lake):
    gt = GroundTruth.from_lists([[0], [1]], 2, kind="t", source="t")
    lake = make_lake("d", {"a": np.eye(2)}, gt)
    ingest(lake, "d", gt, [TechniqueMatrix("b", np.eye(2), "b", "x")], source="t", replace_dataset=False)
    assert lake.partition_values("outcomes", "technique", dataset="d") == ["a", "b"]
    other = GroundTruth.from_lists([[1], [0]], 2, kind="t", source="t")
    with pytest.raises(VprError, match="different ground truth"):
        ingest(lake, "d", other, [TechniqueMatrix("c", np.eye(2), "c", "x")], source="t", replace_dataset=False)


def test_schema_checks_name_the_column(tmp_path):
    lake = Lake(tmp_path / "lake")
    bad = pa.table({"dataset": ["d"], "query_id": [-1], "ref_id": [0]})
    with pytest.raises(VprError, match="ground_truth.*query_id has value -1 below its minimum 0"), lake.transaction() as tx:
        tx.write("ground_truth", bad)
    dup = pa.table({"dataset": ["d", "d"], "query_id": [0, 0], "ref_id": [1, 1]})
    with pytest.raises(VprError, match="key .* is not unique"), lake.transaction() as tx:
        tx.write("ground_truth", dup)
    missing = pa.table({"dataset": ["d"], "query_id": [0]})
    with pytest.raises(VprError, match="columns missing \\['ref_id'\\]"), lake.transaction() as tx:
        tx.write("ground_truth", missing)
    assert not (tmp_path / "lake" / "ground_truth").exists()


def test_empty_lake_has_typed_empty_views(tmp_path):
    with Engine(tmp_path) as eng:
        frame = eng.query("SELECT * FROM outcomes")
    assert frame.height == 0
    assert frame.columns == schema("outcomes").column_names


def test_ground_truth_tolerance_and_ranges():
    gt = GroundTruth.tolerance(4, 4, 1)
    assert gt.lists() == [[0, 1], [0, 1, 2], [1, 2, 3], [2, 3]]
    with pytest.raises(VprError, match="ref id 5 is out of range 0..3"):
        GroundTruth.from_lists([[5]], 4, kind="t", source="gt.csv")


def test_duckdb_file_opens_views(make_lake):
    import duckdb

    lake = make_lake("d", {"a": np.eye(3)}, [[0], [1], [2]])
    con = duckdb.connect(str(lake.root / "lake.duckdb"), read_only=True)
    assert con.execute("SELECT count(*) FROM scores").fetchone() == (9,)
    con.close()


def test_snapshot_reads_and_leftovers(make_lake):
    import os

    from vpr_analytics.lake_check import check_lake

    gt = GroundTruth.from_lists([[0], [1]], 2, kind="t", source="t")
    lake = make_lake("d", {"a": np.eye(2)}, gt)
    reader = Engine(lake.root)  # opened before the re-ingest: keeps its snapshot
    ingest(lake, "d", gt, [TechniqueMatrix("a", np.eye(2)[::-1], "flip", "x")], source="t")
    assert reader.query("SELECT sum(correct::INT) AS n FROM outcomes")["n"][0] == 2
    with Engine(lake.root) as fresh:
        assert fresh.query("SELECT sum(correct::INT) AS n FROM outcomes")["n"][0] == 0
    reader.close()
    # a dead writer's files are ignored by readers, reported and repaired
    stray = lake.root / "scores" / "dataset=d" / "technique=a" / "part-dead-0.parquet"
    stray.write_bytes(b"garbage")
    (lake.root / ".staging" / "dead").mkdir(parents=True)
    assert set(lake.leftovers()) == {stray, lake.root / ".staging" / "dead"}
    with Engine(lake.root) as eng:
        assert eng.query("SELECT count(*) AS n FROM scores")["n"][0] == 4
    assert check_lake(lake) == []
    lake.repair()
    assert lake.leftovers() == [] and not stray.exists()
    assert lake.manifest().retired == {}
    assert all((lake.root / f).is_file() for f in lake.manifest().files)
    # damage is named
    victim = next(f for f in lake.manifest().files if f.startswith("outcomes/"))
    with open(lake.root / victim, "r+b") as fh:
        fh.truncate(os.path.getsize(lake.root / victim) // 2)
    problems = check_lake(lake)
    assert {p.file for p in problems} == {victim}
    assert any("not a readable Parquet file" in p.problem for p in problems)


def test_ad_hoc_sql_stays_inside_the_lake(make_lake, tmp_path):
    from click.testing import CliRunner

    from vpr_analytics.cli.main import cli

    lake = make_lake("d", {"a": np.eye(2)}, [[0], [1]])
    outside = tmp_path / "exported.csv"
    runner = CliRunner()
    ok = runner.invoke(cli, ["--lake", str(lake.root), "sql", "--format", "csv", "SELECT count(*) AS n FROM scores"])
    assert ok.exit_code == 0 and ok.output.splitlines() == ["n", "4"]
    refused = runner.invoke(cli, ["--lake", str(lake.root), "sql", f"COPY (SELECT 1) TO '{outside}'"])
    assert refused.exit_code != 0 and not outside.exists()
    # --allow-external widens what may be read, never what may be written
    still = runner.invoke(cli, ["--lake", str(lake.root), "sql", "--allow-external", f"COPY (SELECT 1 AS x) TO '{outside}'"])
    assert still.exit_code != 0 and not outside.exists()
    outside.write_text("x\n7\n")
    inside_only = runner.invoke(cli, ["--lake", str(lake.root), "sql", f"SELECT x FROM read_csv('{outside}')"])
    assert inside_only.exit_code != 0
    read = runner.invoke(cli, ["--lake", str(lake.root), "sql", "--allow-external", "--format", "csv",
                               f"SELECT x FROM read_csv('{outside}')"])
    assert read.exit_code == 0 and read.output.splitlines() == ["x", "7"]


def test_check_recomputes_outcomes_with_sql(make_lake):
    import pyarrow.parquet as pq

    from vpr_analytics.lake_check import check_outcomes

    rng = np.random.default_rng(3)
    # integer scores: many ties, so the SQL and the ingest's numpy path must agree on every tie rule
    lake = make_lake("d", {"a": rng.integers(0, 3, (6, 5)), "b": rng.integers(0, 3, (6, 5))},
                     [[0], [1, 2], [], [3], [4], [0, 4]])
    assert check_outcomes(lake) == []
    # tamper with one stored outcome (keeping the manifest's hash in step), and it is named
    victim = next(f for f in lake.manifest().files if f.startswith("outcomes/") and "technique=b" in f)
    table = pq.read_table(lake.root / victim)
    flipped = table.set_column(table.schema.get_field_index("correct"), "correct",
                               pa.array([not v for v in table.column("correct").to_pylist()]))
    rewrite_in_step(lake.root, victim, flipped)
    assert [p.file for p in check_outcomes(lake)] == ["outcomes/dataset=d/technique=b"]
