"""The Spark engine against DuckDB (issue 10): on the same lakes, every SQL statistic of sql/
(every pipeline step run in debug mode and compared on both engines, frames given to both, so
the first difference points at one statistic), the main analytics functions end to end (each
engine on its own), and the CLI.
Results must be equal: same columns, dtypes and rows (in order where the SQL orders them),
floats within 1e-9 relative. Marked `spark`: `make test` deselects these, `make test-spark`
runs them; they skip when PySpark or Java is missing."""


from __future__ import annotations

import shutil
from functools import cache

import numpy as np
import polars as pl
import pytest
import sqlglot
from click.testing import CliRunner
from conftest import build_lake

from vpr_analytics import sqlfiles
from vpr_analytics.analytics import (
    catalog,
    complementarity,
    confidence,
    fusion,
    leaderboard,
    metrics,
    oracle,
    protocol,
    sequence,
    significance,
    switchhit,
    voting,
)
from vpr_analytics.analytics.evidence import EvidenceConfig, evidence_table
from vpr_analytics.analytics.folds import fold_frame
from vpr_analytics.cli.main import cli
from vpr_analytics.engine_spark import SparkEngine
from vpr_analytics.settings import ConfidenceSettings

pytestmark = pytest.mark.spark

RTOL = 1e-9  # floats: within 1e-9 relative (plus 1e-12 absolute, for values that should be 0)
ATOL = 1e-12


@cache
def has_order(name: str) -> bool:
    """Whether the statistic's outermost SELECT has an ORDER BY (then row order must match too)."""
    tree = sqlglot.parse_one(sqlfiles.load(name).text, read="duckdb")
    return tree.args.get("order") is not None


def _sortable(frame: pl.DataFrame) -> list[str]:
    return [c for c, t in frame.schema.items() if not isinstance(t, pl.List | pl.Struct)]


def assert_same(duck: pl.DataFrame, spark: pl.DataFrame, *, ordered: bool, what: str) -> None:
    """Same columns, same dtypes, same rows (in order when `ordered`); floats within RTOL."""
    assert duck.columns == spark.columns, f"{what}: columns {duck.columns} != {spark.columns}"
    assert duck.schema == spark.schema, f"{what}: dtypes {duck.schema} != {spark.schema}"
    assert duck.height == spark.height, f"{what}: {duck.height} rows on DuckDB, {spark.height} on Spark"
    if not ordered and duck.height:
        keys = _sortable(duck)
        duck, spark = duck.sort(keys, nulls_last=True), spark.sort(keys, nulls_last=True)
    for col, dtype in duck.schema.items():
        a, b = duck[col], spark[col]
        assert a.is_null().to_list() == b.is_null().to_list(), f"{what}: nulls of {col} differ"
        if dtype.is_float():
            x, y = a.fill_null(0).to_numpy(), b.fill_null(0).to_numpy()
            same = np.isclose(x, y, rtol=RTOL, atol=ATOL, equal_nan=True) | (x == y)
            bad = np.flatnonzero(~same)
            assert not bad.size, f"{what}: {col} differs at row {bad[0]}: {x[bad[0]]!r} vs {y[bad[0]]!r}"
        else:
            assert a.to_list() == b.to_list(), f"{what}: {col} differs"


class Both:
    """An engine for the analytics code that runs every statement on both engines: each frame
    goes to both, each statistic, pipeline step and ad hoc query runs on both and is compared,
    and DuckDB's frame flows on. Pipelines run in debug mode on both engines, so every step is
    compared on its own (the first step that differs is the statistic at fault), and `seen`
    tells which statistics ran."""

    debug = True

    def __init__(self, duck, spark):
        self.duck, self.spark = duck, spark
        self.root = duck.root
        self.seen: set[str] = set()
        self.n_compared = 0

    def compare(self, name: str, a: pl.DataFrame, b: pl.DataFrame, what: str) -> None:
        assert_same(a, b, ordered=has_order(name), what=what)
        self.seen.add(name)
        self.n_compared += 1

    def sql(self, name: str, /, *, inputs=None, **params) -> pl.DataFrame:
        a = self.duck.sql(name, inputs=inputs, **params)
        b = self.spark.sql(name, inputs=inputs, **params)
        self.compare(name, a, b, f"{name} {params}")
        return a

    def arrow(self, name: str, /, *, inputs=None, **params):
        return self.sql(name, inputs=inputs, **params).to_arrow()

    def pipeline(self, name: str, *, debug=None) -> BothPipeline:
        return BothPipeline(self, name)

    def query(self, text: str, params=None) -> pl.DataFrame:
        a = self.duck.query(text, params)
        b = self.spark.query(text, params)
        ordered = sqlglot.parse_one(text, read="duckdb").args.get("order") is not None
        assert_same(a, b, ordered=ordered, what=f"query {text[:60]!r}")
        self.n_compared += 1
        return a

    def register(self, view: str, frame: pl.DataFrame) -> None:
        self.duck.register(view, frame)
        self.spark.register(view, frame)

    def refresh(self) -> None:
        self.duck.refresh()
        self.spark.refresh()


class BothPipeline:
    """A pipeline on each engine, in debug mode: each step is computed on both and compared."""

    def __init__(self, both: Both, name: str):
        self.both = both
        self.a = both.duck.pipeline(name, debug=True)
        self.b = both.spark.pipeline(name, debug=True)

    def has(self, name):
        return self.a.has(name)

    def fresh(self, prefix):
        return self.a.fresh(prefix)

    def frame(self, name, data):
        self.a.frame(name, data)
        return self.b.frame(name, data)

    def step(self, name, statistic, *, inputs=None, materialise=False, **params):
        self.a.step(name, statistic, inputs=inputs, materialise=materialise, **params)
        self.b.step(name, statistic, inputs=inputs, materialise=materialise, **params)
        stat = statistic if isinstance(statistic, str) else statistic.name
        self.both.compare(stat, self.a.fetch_one(name), self.b.fetch_one(name), f"step {name} ({stat}) {params}")
        return name

    def fetch(self, *names):
        return self.a.fetch(*names)

    def fetch_one(self, name):
        return self.a.fetch_one(name)

    def fetch_arrow(self, *names):
        return self.a.fetch_arrow(*names)

    def close(self):
        self.a.close()
        self.b.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# --- the main analytics, end to end on each engine ----------------------------------------------

def analytics(engine, dataset: str, techniques: list[str], datasets: list[str]) -> dict[str, pl.DataFrame]:
    """The main analytics of every family on one engine, as frames keyed by what they are."""
    out: dict[str, pl.DataFrame] = {}
    out["outcomes"] = metrics.outcomes_from_scores(engine, dataset)
    out["technique_metrics"] = metrics.technique_metrics(engine, dataset)
    out["technique_metrics_queries"] = metrics.technique_metrics(engine, dataset, recall_base="queries")
    members = metrics.technique_outcomes(engine, dataset)
    out["system_metrics"] = metrics.system_metrics(engine, members)
    out["pr_curve_points"] = metrics.pr_curve_points(engine, members)
    out["pair_table"] = complementarity.pair_table(engine, dataset)
    out["bounds"] = complementarity.bounds(engine, datasets).table
    out["mcnemar_pairs"] = significance.mcnemar_pairs(engine, significance.technique_outcomes(engine, dataset))
    out["evidence_table"] = evidence_table(engine, dataset, techniques[0], EvidenceConfig(), folds=2)
    out["evidence_thesis"] = evidence_table(engine, dataset, techniques[-1],
                                            EvidenceConfig(bins=4, likelihood="thesis", alpha=0.0, evidence="margin"))
    three = techniques[:3]
    out["switchhit"] = switchhit.switchhit_decisions(engine, dataset, three, switchhit.SwitchHitConfig())
    out["switchhit_dataset"] = switchhit.switchhit_decisions(
        engine, dataset, three, switchhit.SwitchHitConfig(ranking="dataset", reference="current", folds=2))
    out["oracle_subsets"] = oracle.oracle_subsets(engine, dataset, 2, top=3)
    out["oracle_accuracy"] = pl.DataFrame([oracle.oracle_accuracy(engine, dataset, techniques[:3])])
    selection = fusion.fixed_selection(catalog.dataset_query_ids(engine, dataset), techniques[:2])
    fused_fixed = fusion.fuse_selection(engine, dataset, selection)
    out["fusion"] = fused_fixed
    out["rescue"] = fusion.rescue(engine, dataset, selection, fused_fixed)
    ids = catalog.dataset_query_ids(engine, dataset)
    choice, fused = fusion.mpf(engine, dataset, techniques, fold_frame(ids, 2), size=2)
    out["mpf_choice"], out["mpf"] = choice, fused
    config = voting.VoteConfig(top_k=3, folds=2)
    decisions = voting.vote_decisions(engine, dataset, techniques, ["all"], config)
    out["vote_decisions"] = decisions
    out["vote_summary"] = voting.vote_summary(engine, decisions, n_voters=len(techniques), top_k=3)
    # the protocol sweep's SQL on any lake (the support checks of analytics.protocol are engine-free)
    values = pl.DataFrame({"value": [0.0, 1.0, 2.0, 5.0]})
    for name in protocol.PROTOCOLS:
        out[f"sweep_{name}"] = engine.sql("metrics/protocol_sweep", inputs={protocol.SWEEP_INPUT: values},
                                          dataset=dataset, protocol=name)
    # each scheme once against the others, the best single technique and MPF; the leaderboard over
    # the derived views (system_runs, system_outcomes)
    out["vote_significance"] = voting.vote_significance(engine, decisions, dataset, techniques, config)
    out["leaderboard"] = leaderboard.leaderboard(engine, dataset)
    # the four estimators' quality (AUC-PR, AUROC) and, after calibration on 2 folds, ECE, Brier
    # and the reliability bins (docs/methods.md §12), both calibrators
    for calibration in ("isotonic", "bins"):
        quality = confidence.confidence_table(engine, dataset, techniques,
                                              ConfidenceSettings(folds=2, calibration=calibration))
        out[f"confidence_{calibration}"] = quality.table
        out[f"confidence_{calibration}_reliability"] = quality.reliability
    # sequence matching (docs/methods.md §13) of the first technique, every normalisation, edges and
    # velocities other than 1 (the source is made directly: these small GTs are not frame-aligned)
    for how, length, velocities in (("minmax", 5, [1.0]), ("zscore", 3, [0.5, 1.0, 2.0]), ("none", 7, [0.8, 1.25])):
        src = sequence.sequence_source(engine, dataset, techniques[0])
        out[f"seq_{how}"] = sequence.seq_block(engine, src, sequence.offsets_frame(length, velocities), length,
                                               how, 0, src.n_queries).sort("query_id", "ref_id")
    return out


def assert_same_analytics(duck, spark, dataset: str, techniques: list[str], datasets: list[str]) -> int:
    a = analytics(duck, dataset, techniques, datasets)
    b = analytics(spark, dataset, techniques, datasets)
    assert a.keys() == b.keys()
    for key in a:
        assert_same(a[key], b[key], ordered=True, what=key)
    return len(a)


# --- small lakes ----------------------------------------------------------------------------------

def _random_lake(make_lake):
    rng = np.random.default_rng(7)
    q, r = 14, 11
    mats = {t: rng.random((q, r)).astype(np.float32) for t in ("alpha", "beta", "gamma", "delta")}
    gt = [[i % r] if i % 5 else [i % r, (i + 1) % r] for i in range(q)]
    gt[3] = []  # a query without GT
    lake = make_lake("rand", mats, gt)
    mats2 = {t: rng.random((9, 7)).astype(np.float32) for t in ("alpha", "beta", "gamma")}
    build_lake(lake.root, "other", mats2, [[i % 7] for i in range(9)])
    return lake, "rand", ["alpha", "beta", "delta", "gamma"], ["rand", "other"]


def _tied_lake(make_lake):
    """Scores on a coarse grid (ties everywhere), a technique with constant rows, and a
    technique right on every query (complementarity 0/0 -> NaN against it)."""
    rng = np.random.default_rng(3)
    q, r = 12, 8
    gt = [[i % r] for i in range(q)]
    gt[5] = []
    grid = (rng.integers(0, 4, size=(q, r)) / 4).astype(np.float32)
    const = np.full((q, r), 0.5, dtype=np.float32)
    oracle = np.zeros((q, r), dtype=np.float32)
    for i, refs in enumerate(gt):
        oracle[i, refs] = 1.0
    coarse = (rng.integers(0, 3, size=(q, r)) / 2).astype(np.float32)
    lake = make_lake("ties", {"grid": grid, "const": const, "oracle": oracle, "coarse": coarse}, gt)
    build_lake(lake.root, "ties2", {"grid": grid[:6], "coarse": coarse[:6]}, gt[:6])
    return lake, "ties", ["coarse", "const", "grid", "oracle"], ["ties", "ties2"]


SMALL = {"random": _random_lake, "ties": _tied_lake}


@pytest.mark.parametrize("kind", sorted(SMALL))
def test_every_statistic_small(kind, make_lake, engine_pair):
    lake, dataset, techniques, datasets = SMALL[kind](make_lake)
    both = Both(*engine_pair(lake))
    analytics(both, dataset, techniques, datasets)
    missing = sorted(set(sqlfiles.available()) - both.seen)
    assert not missing, f"statistics no analytics of tests/test_spark_parity.py runs: {missing}"
    assert both.n_compared > 60


def test_analytics_small(make_lake, engine_pair):
    """Each engine on its own outputs throughout (test_every_statistic_small feeds both DuckDB's):
    catches analytics code that leans on the row order of an unordered statement."""
    lake, dataset, techniques, datasets = _tied_lake(make_lake)
    assert assert_same_analytics(*engine_pair(lake), dataset, techniques, datasets) >= 15


def test_empty_registered_frame_and_empty_table(make_lake, engine_pair):
    lake, dataset, techniques, _ = _random_lake(make_lake)
    duck, spark = engine_pair(lake)
    both = Both(duck, spark)
    empty = pl.DataFrame(schema={"system": pl.String, "query_id": pl.Int32, "correct": pl.Boolean, "score": pl.Float64})
    pairs = pl.DataFrame({"first": ["a"], "second": ["b"]})
    assert both.sql("significance/discordant_counts", inputs={significance.INPUT: empty,
                                                                significance.PAIRS: pairs}).height == 0
    # result tables nobody wrote yet are empty typed views on both engines
    a = duck.query("SELECT * FROM complementarity_pairs")
    b = spark.query("SELECT * FROM complementarity_pairs")
    assert a.height == 0
    assert_same(a, b, ordered=True, what="complementarity_pairs")


def test_ad_hoc_queries_and_list_parameters(make_lake, engine_pair):
    lake, dataset, techniques, _ = _random_lake(make_lake)
    duck, spark = engine_pair(lake)
    text = ("SELECT technique, count(*) AS n, avg(CAST(correct AS DOUBLE)) AS accuracy, sum(first_correct_rank) AS s "
            "FROM outcomes WHERE dataset = $d AND list_contains($ts, technique) GROUP BY technique ORDER BY technique")
    params = {"d": dataset, "ts": techniques[:2]}
    a, b = duck.query(text, params), spark.query(text, params)
    assert a.height == 2
    assert_same(a, b, ordered=True, what="ad hoc")  # sum(int) is HUGEINT on DuckDB: Spark's bigint cast to it


def test_spark_errors_carry_the_spark_sql(make_lake, engine_pair):
    lake, *_ = _random_lake(make_lake)
    _, spark = engine_pair(lake)
    from vpr_analytics.engine import SqlError

    with pytest.raises(SqlError) as info:
        spark.query("SELECT no_such_column FROM outcomes")
    assert "no_such_column" in info.value.sql and "failed" in str(info.value)


def test_a_lake_given_as_a_uri(make_lake, spark_session):
    """A lake named by a Hadoop URI: the manifest is read through Spark (file:// here; s3a:// and
    hdfs:// go the same way, untested)."""
    lake, dataset, *_ = _random_lake(make_lake)
    with SparkEngine(f"file://{lake.root.resolve()}", spark=spark_session) as uri_engine, \
            SparkEngine(lake.root, spark=spark_session) as path_engine:
        assert isinstance(uri_engine.root, str)
        a = metrics.outcomes_from_scores(path_engine, dataset)
        b = metrics.outcomes_from_scores(uri_engine, dataset)
        assert a.height > 0
        assert_same(a, b, ordered=True, what="outcomes over a file:// URI")


def test_refresh_sees_a_new_commit(make_lake, engine_pair):
    lake, *_ = _random_lake(make_lake)
    _, spark = engine_pair(lake)
    before = spark.query("SELECT count(DISTINCT dataset) AS n FROM datasets")["n"][0]
    build_lake(lake.root, "third", {"alpha": np.eye(3, dtype=np.float32)}, [[0], [1], [2]])
    assert spark.query("SELECT count(DISTINCT dataset) AS n FROM datasets")["n"][0] == before  # a snapshot
    spark.refresh()
    assert spark.query("SELECT count(DISTINCT dataset) AS n FROM datasets")["n"][0] == before + 1


# --- SPEDTEST (and corridor) from ../shared -------------------------------------------------------

REAL_TECHNIQUES = ["netvlad", "amosnet", "cohog", "hog", "calc"]


@pytest.fixture(scope="module")
def real_pair(real_lake, spark_session):
    from vpr_analytics.engine import Engine

    duck, spark = Engine(real_lake.root), SparkEngine(real_lake.root, spark=spark_session)
    yield duck, spark
    duck.close()
    spark.close()


@pytest.mark.slow
def test_every_statistic_spedtest(real_pair):
    both = Both(*real_pair)
    analytics(both, "spedtest", REAL_TECHNIQUES, ["spedtest", "corridor"])
    assert set(sqlfiles.available()) <= both.seen


CLI_COMMANDS = [
    ["metrics", "--dataset", "spedtest"],
    ["sql", "select technique, count(*) as n, avg(top1_score) as s from outcomes group by technique order by technique"],
    ["complementarity", "--dataset", "spedtest"],
    ["complementarity", "bounds", "--dataset", "spedtest", "--dataset", "corridor"],
    ["mcnemar", "--dataset", "spedtest"],
    ["oracle", "--dataset", "spedtest", "--size", "3"],
    ["evidence", "--dataset", "spedtest", "--technique", "netvlad"],
    ["switchhit", "--dataset", "corridor", "--techniques", "netvlad,amosnet,cohog"],
    ["switchhit", "--dataset", "corridor", "--techniques", "netvlad,amosnet,cohog", "--decisions"],
    ["fuse", "--dataset", "spedtest", "--techniques", "hog,cohog,netvlad"],
    ["vote", "--dataset", "spedtest", "--techniques", "netvlad,amosnet,cohog,hog,calc", "--scheme", "all"],
    ["leaderboard", "--dataset", "spedtest"],  # after the runs above: techniques, SwitchHit, fusion, voting
]


@pytest.fixture(scope="module")
def real_lake_copy(real_lake, tmp_path_factory):
    """A copy of the real lake, so commands that write result tables leave the shared one alone."""
    root = tmp_path_factory.mktemp("spark-cli") / "lake"
    shutil.copytree(real_lake.root, root)
    return root


def _cli_csv(root, engine: str, args: list[str]) -> pl.DataFrame:
    result = CliRunner().invoke(cli, ["--lake", str(root), "--engine", engine, *args, "--format", "csv"])
    assert result.exit_code == 0, f"vpr --engine {engine} {' '.join(args)}: {result.output}"
    import io

    return pl.read_csv(io.StringIO(result.stdout), infer_schema_length=None)


@pytest.mark.slow
@pytest.mark.parametrize("args", CLI_COMMANDS, ids=[
    "metrics", "sql", "complementarity", "bounds", "mcnemar", "oracle", "evidence", "switchhit",
    "switchhit-decisions", "fuse", "vote", "leaderboard"])
def test_cli_same_output_spedtest(args, real_lake_copy, spark_session):
    a = _cli_csv(real_lake_copy, "duckdb", args)
    b = _cli_csv(real_lake_copy, "spark", args)
    assert a.height > 0
    assert_same(a, b, ordered=True, what=" ".join(args))
