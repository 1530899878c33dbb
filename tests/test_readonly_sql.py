"""`vpr sql` is read-only: every write attempt is refused by statement type before anything
runs, and every file of the lake is byte-identical afterwards."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from lake_helpers import every_file, run

from vpr_analytics.readonly import check_read_only, reads

REFUSED = "Error: vpr sql runs read-only queries; {} is refused"


@pytest.fixture(scope="module")
def lake(tmp_path_factory):
    from conftest import build_lake

    root = tmp_path_factory.mktemp("ro") / "lake"
    rng = np.random.default_rng(0)
    built = build_lake(root, "d", {"a": rng.random((6, 5)), "b": rng.random((6, 5))}, [[0], [1], [], [3], [4], [0]])
    run(["--lake", str(root), "metrics", "-d", "d", "--format", "csv"])  # a result table too
    return built


def write_attempts(root: Path, outside: Path) -> list[tuple[str, str]]:
    """(SQL text, the statement type named in its refusal): each tries to change the lake,
    write outside it, or change the session so that a later statement could."""
    part = next(p for p in sorted(root.rglob("*.parquet")) if "scores" in p.parts)
    return [
        (f"COPY (SELECT 42 AS x) TO '{root}/_manifest.json' (FORMAT csv)", "COPY"),
        (f"COPY (SELECT * FROM scores) TO '{part}' (FORMAT parquet)", "COPY"),
        (f"COPY (SELECT 1) TO '{outside}/x.csv'", "COPY"),
        (f"COPY scores TO '{root}/dump' (FORMAT parquet, PARTITION_BY (technique))", "COPY"),
        (f"COPY scores FROM '{outside}/in.csv'", "COPY"),
        (f"EXPORT DATABASE '{root}/export'", "EXPORT"),
        (f"IMPORT DATABASE '{outside}'", "PRAGMA (IMPORT)"),
        ("COPY FROM DATABASE memory TO other", "PRAGMA (COPY)"),
        (f"ATTACH '{root}/x.duckdb' AS x", "ATTACH"),
        (f"ATTACH '{root}/lake.duckdb' AS l", "ATTACH"),
        ("DETACH memory", "DETACH"),
        (f"CREATE TABLE t AS SELECT * FROM read_parquet('{part}')", "CREATE"),
        ("CREATE OR REPLACE VIEW scores AS SELECT 1 AS similarity", "CREATE"),
        ("CREATE TEMP TABLE t (a INTEGER)", "CREATE"),
        ("CREATE MACRO twice(x) AS 2 * x", "CREATE"),
        ("CREATE TYPE mood AS ENUM ('a', 'b')", "CREATE"),
        ("CREATE SECRET (TYPE s3, KEY_ID 'k', SECRET 's')", "CREATE"),
        ("INSERT INTO scores SELECT * FROM scores", "INSERT"),
        ("UPDATE scores SET similarity = 0", "UPDATE"),
        ("DELETE FROM scores", "DELETE"),
        ("MERGE INTO scores USING scores AS s ON false WHEN MATCHED THEN DELETE", "MERGE INTO"),
        ("DROP VIEW scores", "DROP"),
        ("DEALLOCATE p", "DROP (DEALLOCATE)"),
        ("ALTER VIEW scores RENAME TO s", "ALTER"),
        ("COMMENT ON VIEW scores IS 'x'", "ALTER (COMMENT)"),
        ("SET threads = 1", "SET"),
        ("SET allowed_directories = ['/']", "SET"),
        ("SET enable_external_access = true", "SET"),
        ("RESET enable_external_access", "SET (RESET)"),
        ("SET VARIABLE x = 1", "SET"),
        ("USE memory", "SET (USE)"),
        (f"PRAGMA profiling_output = '{root}/profile.json'", "SET (PRAGMA)"),
        ("PRAGMA memory_limit = '1GB'", "SET (PRAGMA)"),
        ("PRAGMA enable_profiling", "PRAGMA enable_profiling"),
        ("PRAGMA enable_checkpoint_on_shutdown", "PRAGMA enable_checkpoint_on_shutdown"),
        ("INSTALL httpfs", "LOAD (INSTALL)"),
        ("LOAD httpfs", "LOAD"),
        (f"LOAD '{outside}/evil.duckdb_extension'", "LOAD"),
        ("CALL pragma_version()", "CALL"),
        ("CHECKPOINT", "CALL (CHECKPOINT)"),
        ("FORCE CHECKPOINT", "CALL (FORCE)"),
        ("VACUUM", "VACUUM"),
        ("ANALYZE", "VACUUM (ANALYZE)"),
        ("BEGIN TRANSACTION", "TRANSACTION (BEGIN)"),
        ("PREPARE p AS SELECT 1", "PREPARE"),
        ("EXECUTE p", "EXECUTE"),
        ("PIVOT scores ON technique USING max(similarity)", "MULTI (a statement DuckDB runs as several, e.g. PIVOT without an IN list)"),
        ("UPDATE EXTENSIONS", "a statement of a type unknown to duckdb's Python API (29 is not a valid StatementType.)"),
        # hidden behind reads
        (f"SELECT count(*) FROM scores; COPY (SELECT 1) TO '{root}/x.csv'", "COPY"),
        (f"SELECT 1;\n-- a comment\nATTACH '{root}/y.duckdb'", "ATTACH"),
        (f"/* x */ COPY (SELECT 1) TO '{root}/z.csv'", "COPY"),
        (f"EXPLAIN ANALYZE COPY (SELECT 1) TO '{root}/e.csv'", "COPY"),
        ("EXPLAIN (FORMAT json) DELETE FROM scores", "DELETE"),
        ("WITH x AS (DELETE FROM scores RETURNING *) SELECT count(*) FROM x", "DELETE inside a SELECT"),
        ("SELECT * FROM (WITH y AS (UPDATE scores SET similarity = 0 RETURNING 1) SELECT * FROM y)",
         "UPDATE inside a SELECT"),
        ("WITH x AS MATERIALIZED (INSERT INTO scores SELECT * FROM scores RETURNING 1) SELECT 1", "INSERT inside a SELECT"),
    ]


READS = [
    ("SELECT count(*) AS n FROM scores", "n"),
    ("WITH s AS (SELECT * FROM outcomes) SELECT count(*) AS n FROM s", "n"),
    ("VALUES (1, 2)", "col0"),
    ("FROM datasets SELECT dataset", "dataset"),
    ("DESCRIBE scores", "column_name"),
    ("SHOW TABLES", "name"),
    ("SUMMARIZE outcomes", "column_name"),
    ("EXPLAIN SELECT * FROM scores", "explain_key"),
    ("EXPLAIN ANALYZE SELECT count(*) FROM scores", "explain_key"),
    ("PRAGMA table_info('scores')", "cid"),
    ("PRAGMA version", "library_version"),
    ("PIVOT outcomes ON correct IN (true, false) USING count(*) GROUP BY technique", "technique"),
    ("SELECT 1 AS a; SELECT count(*) AS n FROM technique_metrics", "n"),
    ("SELECT count(*) AS n FROM read_parquet('{root}/scores/*/*/*.parquet')", "n"),
]


def test_every_write_attempt_is_refused_and_the_lake_unchanged(lake, tmp_path):
    root = lake.root
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "in.csv").write_text("dataset,technique,query_id,ref_id,similarity\nd,a,0,0,1\n")
    attempts = write_attempts(root, outside)
    before = every_file(root)
    refused: dict[str, int] = {}
    for text, kind in attempts:
        for extra in ([], ["--allow-external"]):
            code, out, err = run(["--lake", str(root), "sql", *extra, text])
            assert code == 1, (text, out, err)
            assert err.splitlines() == [REFUSED.format(kind)], (text, err)
            assert every_file(root) == before, text
        refused[kind] = refused.get(kind, 0) + 1
    assert sorted(p.name for p in outside.iterdir()) == ["in.csv"]
    assert len(attempts) >= 50 and len(refused) >= 30


def test_write_attempts_from_a_file_are_refused(lake, tmp_path):
    script = tmp_path / "untrusted.sql"
    script.write_text(f"SELECT 1;\nCOPY (SELECT 42 AS x) TO '{lake.root}/_manifest.json' (FORMAT csv);\n")
    before = every_file(lake.root)
    code, _, err = run(["--lake", str(lake.root), "sql", "--file", str(script), "--allow-external"])
    assert code == 1 and err.splitlines() == [REFUSED.format("COPY")]
    assert every_file(lake.root) == before


def test_reads_run_and_change_nothing(lake):
    before = every_file(lake.root)
    for text, column in READS:
        code, out, err = run(["--lake", str(lake.root), "sql", "--format", "csv", text.format(root=lake.root)])
        assert code == 0, (text, err)
        assert out.splitlines()[0].split(",")[0] == column, (text, out)
        assert every_file(lake.root) == before, text


def test_a_fresh_process_prints_one_error_line(lake):
    before = every_file(lake.root)
    proc = subprocess.run([sys.executable, "-m", "vpr_analytics.cli", "--lake", str(lake.root), "sql",
                           f"SELECT 1; ATTACH '{lake.root}/x.duckdb'"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1
    assert proc.stderr.splitlines() == [REFUSED.format("ATTACH")]
    assert proc.stdout == ""
    assert every_file(lake.root) == before


def test_what_a_query_reads():
    assert check_read_only("SELECT * FROM scores JOIN outcomes USING (query_id)").tables == {"scores", "outcomes"}
    assert not check_read_only("SELECT * FROM range(3)").files
    assert check_read_only("SELECT * FROM read_parquet('x.parquet')").files
    assert check_read_only("SELECT * FROM query('SELECT * FROM scores')").files  # a query in a string
    assert reads("SELECT 1; SELECT * FROM scores").tables == {"scores"}
    assert reads("COPY x TO 'y'") is None
