"""Shared fixtures: small lakes built from numpy matrices, and the real data in ../shared."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vpr_analytics.ingest.core import TechniqueMatrix, ingest
from vpr_analytics.ingest.ground_truth import GroundTruth
from vpr_analytics.lake import Lake

REPO = Path(__file__).resolve().parents[1]
SHARED_DATASETS = REPO.parent / "shared" / "datasets"
VPRBENCH = SHARED_DATASETS / "vpr-bench"
NORDLAND = SHARED_DATASETS / "nordland"


def require_shared(path: Path = SHARED_DATASETS) -> Path:
    """Skip (with the reason) when ../shared/datasets is not beside the repository."""
    if not path.exists():
        pytest.skip(f"real data not found at {path} (../shared/datasets beside the repo)")
    return path


def build_lake(root: Path, dataset: str, matrices: dict[str, np.ndarray], gt: GroundTruth | list[list[int]]) -> Lake:
    """Ingest `matrices` (technique -> Q x R similarity) with `gt` into a lake at `root`."""
    lake = Lake(root)
    some = next(iter(matrices.values()))
    if not isinstance(gt, GroundTruth):
        gt = GroundTruth.from_lists(gt, some.shape[1], kind="test", source="test")
    ingest(lake, dataset, gt, [TechniqueMatrix(t, m, "test", "test matrix") for t, m in matrices.items()], source="test")
    return lake


@pytest.fixture
def make_lake(tmp_path: Path):
    """make_lake(dataset, {technique: matrix}, gt) -> Lake in a fresh temporary folder."""
    counter = iter(range(1000))

    def make(dataset: str, matrices: dict[str, np.ndarray], gt) -> Lake:
        return build_lake(tmp_path / f"lake{next(counter)}", dataset, matrices, gt)

    return make


@pytest.fixture(scope="session")
def real_lake(tmp_path_factory) -> Lake:
    """A lake with SPEDTEST and Corridor (all 10 VPR-Bench techniques) from ../shared."""
    require_shared(VPRBENCH)
    from vpr_analytics.ingest.vprbench import ingest_vprbench

    lake = Lake(tmp_path_factory.mktemp("real") / "lake")
    for ds in ("SPEDTEST", "corridor"):
        ingest_vprbench(lake, VPRBENCH, ds)
    return lake


# --- both engines (issue 10): one local Spark session per test run -------------------------------

@pytest.fixture(scope="session")
def spark_session():
    """One local Spark session for the whole run (local[2], no UI, 4 shuffle partitions);
    skips, with the reason, when PySpark or Java is missing."""
    from vpr_analytics.engine_spark import start_session, unavailable_reason

    reason = unavailable_reason()
    if reason:
        pytest.skip(reason)
    # whole-stage code generation off: on the tiny test tables compiling each plan costs more
    # than running it (about a third of the suite's time); the results are the same
    spark = start_session("local[2]", conf={"spark.sql.codegen.wholeStage": "false"})
    yield spark
    spark.stop()


@pytest.fixture
def engine_pair(request):
    """engine_pair(lake) -> (DuckDB Engine, SparkEngine) over the same lake, closed after the test.
    Mark the test `@pytest.mark.spark` (so `make test` deselects it)."""
    from vpr_analytics.engine import Engine
    from vpr_analytics.engine_spark import SparkEngine

    spark = request.getfixturevalue("spark_session")
    opened = []

    def open_pair(lake):
        root = getattr(lake, "root", lake)
        pair = (Engine(root), SparkEngine(root, spark=spark))
        opened.extend(pair)
        return pair

    yield open_pair
    for engine in opened:
        engine.close()


@pytest.fixture(params=["duckdb", pytest.param("spark", marks=pytest.mark.spark)])
def open_engine(request):
    """open_engine(lake) -> this parametrisation's engine: a test using it runs on DuckDB and,
    under the `spark` marker, again on Spark."""
    from vpr_analytics.engine import Engine

    opened = []

    def open_one(lake):
        root = getattr(lake, "root", lake)
        if request.param == "spark":
            from vpr_analytics.engine_spark import SparkEngine

            engine = SparkEngine(root, spark=request.getfixturevalue("spark_session"))
        else:
            engine = Engine(root)
        opened.append(engine)
        return engine

    yield open_one
    for engine in opened:
        engine.close()
