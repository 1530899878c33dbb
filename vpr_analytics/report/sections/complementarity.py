"""Complementarity (thesis chapter 3): C_BA heat maps, per-primary bars across datasets, radar
charts of the bounds, the MAPE table and the oracle subset gains."""

from __future__ import annotations

import polars as pl

from .. import charts, radar
from ..data import ReportData
from ..items import Entry

SECTION = ("complementarity", "Complementarity",
           "C_BA = T / (T + F): the share of the queries the primary A gets wrong that the secondary B gets "
           "right (docs/methods.md §2). MAPE is the accuracy of an oracle choosing whichever of A, B is right.")


def _pairs(data: ReportData, ds: str) -> pl.DataFrame | None:
    frame = data.rows("complementarity_pairs", ds)
    return None if frame is None else data.filter_techniques(frame, "primary", "secondary")


def heatmap(data: ReportData, datasets: list[str]):  # noqa: ANN201
    (ds,) = datasets
    pairs = _pairs(data, ds)
    if pairs is None:
        return None
    return charts.heatmap(
        pairs, row="primary", col="secondary", value="complementarity", title=f"C_BA on {ds} (primary x secondary)",
        row_title="Primary A", col_title="Secondary B", value_title="C_BA",
        extra_tooltip=[("secondary_only", "quantitative", "T: only B right"),
                       ("both_wrong", "quantitative", "F: both wrong"), ("mape", "quantitative", "MAPE")],
        note="empty cells: A is never wrong (C_BA undefined)" if pairs["complementarity"].is_nan().any() else None,
    )


def bars_across_datasets(data: ReportData, datasets: list[str]):  # noqa: ANN201
    """C_BA per primary grouped by dataset: only with two datasets or more (with one it would
    repeat the heat map)."""
    frames = [p for p in (_pairs(data, ds) for ds in datasets) if p is not None]
    if len(frames) < 2:
        return None
    frame = pl.concat([f.select("dataset", "primary", "secondary", "complementarity") for f in frames])
    return charts.grouped_bars(
        frame, facet="primary", x="secondary", offset="dataset", value="complementarity",
        title="C_BA per primary across datasets", facet_title="Primary A", x_title="Secondary B",
        offset_title="Dataset", value_title="C_BA",
    )


def bounds_radar(data: ReportData, datasets: list[str]):  # noqa: ANN201
    """Lower / median / upper C_BA over the datasets, as `vpr complementarity bounds` stored them
    under each dataset of the set (complementarity_bounds)."""
    usable = [ds for ds in datasets if len(data.techniques(ds)) >= 2]
    if len(usable) < 2:
        return None
    name = "+".join(sorted(usable))
    stored = [data.rows("complementarity_bounds", ds, dataset_set=name) for ds in usable]
    if any(rows is None for rows in stored):
        flags = " ".join(f"-d {ds}" for ds in sorted(usable))
        data.note(f"bounds of C_BA over {', '.join(sorted(usable))} are not stored: run "
                  f"`vpr complementarity bounds {flags}` to draw their radar")
        return None
    table = data.filter_techniques(stored[0], "primary", "secondary")  # type: ignore[arg-type]
    long = table.sort("primary", "secondary").unpivot(index=["primary", "secondary"],
                                                      on=["lower", "median", "upper"],
                                                      variable_name="bound", value_name="c_ba")
    geometry = radar.radar_geometry(long, panel="primary", axis="secondary", series="bound", value="c_ba",
                                    max_value=1.0)
    return radar.radar(geometry, title=f"Bounds of C_BA over {', '.join(usable)} per primary",
                       panel_title="Primary A", axis_title="Secondary B", series_title="Bound", value_title="C_BA",
                       note="rings at C_BA = 0.25, 0.5, 0.75, 1; a missing bound (A never wrong) sits at the centre")


def mape_table(data: ReportData, datasets: list[str]) -> tuple[str, pl.DataFrame] | None:
    (ds,) = datasets
    pairs = _pairs(data, ds)
    if pairs is None:
        return None
    wide = pairs.pivot(on="secondary", index="primary", values="mape", sort_columns=True).sort("primary")
    return f"MAPE on {ds} (rows: primary A, columns: secondary B)", wide


def oracle_gains(data: ReportData, datasets: list[str]):  # noqa: ANN201
    (ds,) = datasets
    subsets = data.rows("oracle_subsets", ds)
    if subsets is None:
        return None
    best = subsets.filter(pl.col("rank") == 1).sort("size")
    long = best.select(
        "size", "oracle_accuracy", "method", pl.col("techniques").list.join(" + ").alias("subset"),
        pl.col("techniques").alias("technique"), pl.col("marginal_gains").alias("gain"),
    ).explode("technique", "gain").with_columns(pl.int_range(pl.len()).over("size").alias("step"))
    return charts.subset_gains(long, f"Best oracle subset per size on {ds}")


ENTRIES = [
    Entry("complementarity-heatmap", "complementarity", "C_BA heat map, primary x secondary", heatmap),
    Entry("complementarity-bars", "complementarity", "C_BA per primary, grouped by dataset",
          bars_across_datasets, per_dataset=False),
    Entry("bounds-radar", "complementarity", "lower / median / upper C_BA per primary over the datasets "
          "(complementarity_bounds, written by vpr complementarity bounds)",
          bounds_radar, per_dataset=False),
    Entry("mape-table", "complementarity", "MAPE per pair", mape_table, kind="table"),
    Entry("oracle-gains", "complementarity", "best oracle subsets by size with each member's gain", oracle_gains),
]
