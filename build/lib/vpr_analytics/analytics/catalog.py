"""What a dataset holds: its technique ids and query ids, as the analyses look them up."""

from __future__ import annotations

import numpy as np

from ..engine import Engine


def dataset_techniques(engine: Engine, dataset: str) -> list[str]:
    """The technique ids of `dataset` (the `techniques` table), ascending."""
    frame = engine.query("SELECT DISTINCT technique FROM techniques WHERE dataset = $d ORDER BY technique",
                         {"d": dataset})
    return frame["technique"].to_list()


def dataset_query_ids(engine: Engine, dataset: str) -> np.ndarray:
    """The query ids of `dataset` (those with outcomes), ascending."""
    frame = engine.query("SELECT DISTINCT query_id FROM outcomes WHERE dataset = $d ORDER BY query_id",
                         {"d": dataset})
    return frame["query_id"].to_numpy()
