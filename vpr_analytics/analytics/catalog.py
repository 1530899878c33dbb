"""What a dataset holds: its technique ids and query ids, as the analyses look them up."""

from __future__ import annotations

import numpy as np

from ..engine import Engine


def dataset_techniques(engine: Engine, dataset: str) -> list[str]:
    """The technique ids of `dataset` (the `techniques` table), ascending."""
    frame = engine.query("SELECT DISTINCT technique FROM techniques WHERE dataset = $d ORDER BY technique",
                         {"d": dataset})
    return frame["technique"].to_list()


def dataset_query_ids(engine: Engine, dataset: str, techniques: list[str] | None = None) -> np.ndarray:
    """The query ids of `dataset` (those with outcomes; of `techniques` when given), ascending."""
    if techniques is None:
        frame = engine.query("SELECT DISTINCT query_id FROM outcomes WHERE dataset = $d ORDER BY query_id",
                             {"d": dataset})
    else:
        frame = engine.query("SELECT DISTINCT query_id FROM outcomes WHERE dataset = $d "
                             "AND list_contains($t, technique) ORDER BY query_id", {"d": dataset, "t": list(techniques)})
    return frame["query_id"].to_numpy()


def technique_query_counts(engine: Engine, dataset: str) -> list[tuple[str, int]]:
    """(technique, number of queries with outcomes) for each technique of `dataset`, by id."""
    frame = engine.query("SELECT technique, count(*) AS n FROM outcomes WHERE dataset = $d GROUP BY technique "
                         "ORDER BY technique", {"d": dataset})
    return [(str(t), int(n)) for t, n in frame.iter_rows()]
