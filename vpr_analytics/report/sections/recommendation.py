"""The Recommendation, at the top of the Findings (docs/methods.md §14): which system to deploy,
its honest (nested cross-validation) accuracy against the best-single procedure with McNemar,
the selection optimism, the transfers stored for the dataset, and a chart of each family's best
candidate per outer fold. Everything comes from the stored result tables recommendations and
recommend_folds (`vpr recommend`, `vpr pipeline`)."""

from __future__ import annotations

import polars as pl

from ...display import format_float
from .. import charts
from ..data import ReportData
from ..items import Entry, Line


def _stored(data: ReportData, ds: str) -> pl.DataFrame | None:
    return data.rows("recommendations", ds)


def _interval(row: dict, prefix: str) -> str:
    return f"[{row[prefix + '_low']:.3f}, {row[prefix + '_high']:.3f}]"


def recommendation_line(row: dict) -> Line:
    """The stored recommendation as sentences: the pick, honest vs best-single, McNemar, optimism."""
    n = row["n_queries"]
    transfer = row["evaluation"] == "transfer"
    honest = (f"on {row['dataset']} after selecting and fitting on {row['train_dataset']}" if transfer
              else f"pooled over {row['folds']} outer folds, each pick chosen on the other folds")
    verdict = ("significantly better than" if row["significant"] and row["n_sf"] > row["n_fs"] else
               "significantly worse than" if row["significant"] else "not significantly different from")
    optimism = (f"{row['optimism_queries']:+d} queries" if row["optimism_queries"] is not None
                else f"{row['optimism_accuracy']:+.3f} in accuracy")
    text = (f"Deploy {row['pick']} ({row['pick_family']}, at most {row['pick_cost']} technique(s) per query; "
            f"chosen from {row['n_candidates']} candidates"
            + (f" costing at most {format_float(row['max_cost'], 3)}" if row["max_cost"] is not None else "")
            + f"). Honest accuracy {honest}: {row['held_out_accuracy']:.3f} {_interval(row, 'held_out_accuracy')} "
            f"({row['held_out_n_correct']}/{n}), {verdict} the best-single procedure "
            f"(final pick {row['best_single']}; {row['best_single_accuracy']:.3f} {_interval(row, 'best_single_accuracy')}, "
            f"{row['best_single_n_correct']}/{n}; McNemar N_sf = {row['n_sf']}, N_fs = {row['n_fs']}, "
            f"Z = {row['z']:.2f}, p = {format_float(row['p'], 2)}). In-sample, where it was chosen, it gets "
            f"{row['in_sample_n_correct']}/{row['in_sample_n_queries']} ({row['in_sample_accuracy']:.3f}): "
            f"the selection optimism is {optimism}.")
    verdict_attr = "transfer" if transfer else ("beats" if row["significant"] and row["n_sf"] > row["n_fs"]
                                                 else "not-significant")
    return Line(text, {"family": row["pick_family"], "system": row["pick"], "verdict": verdict_attr,
                       "train-dataset": row["train_dataset"]})


def summary(data: ReportData, datasets: list[str]) -> tuple[str, list[Line]] | None:
    (ds,) = datasets
    stored = _stored(data, ds)
    if stored is None:
        data.note(f"{ds}: no stored recommendation: run `vpr recommend -d {ds}` (or `vpr pipeline`)")
        return None
    rows = stored.with_columns((pl.col("train_dataset") != ds).alias("_t")).sort("_t", "train_dataset")
    return (f"Recommendation for {ds}: which system to deploy, estimated by nested cross-validation",
            [recommendation_line(r) for r in rows.iter_rows(named=True)])


def per_fold(data: ReportData, datasets: list[str]):  # noqa: ANN201 - an altair chart
    (ds,) = datasets
    folds = data.rows("recommend_folds", ds, train_dataset=ds, role="family")
    if folds is None:
        return None
    shown = folds.with_columns((pl.col("held_out_n_correct") / pl.col("held_out_n_queries")).alias("accuracy"),
                               ("fold " + pl.col("fold").cast(pl.String)).alias("outer_fold"))
    return charts.grouped_bars(
        shown, facet="outer_fold", x="family", offset="family", value="accuracy",
        title=f"Each family's best candidate per outer fold on {ds}: held-out accuracy",
        facet_title="outer fold", x_title="family", offset_title="family", value_title="held-out accuracy",
        note="the candidate with the most correct training queries of the family (ties: lower cost, then name); "
             "hover for its name", columns=4)


def fold_table(data: ReportData, datasets: list[str]) -> tuple[str, pl.DataFrame, str] | None:
    (ds,) = datasets
    folds = data.rows("recommend_folds", ds, train_dataset=ds)
    if folds is None:
        return None
    order = {"pick": 0, "best_single": 1, "family": 2}
    frame = (folds.with_columns(pl.col("role").replace_strict(order, return_dtype=pl.Int32).alias("_r"))
             .sort("_r", "fold", "family").drop("_r")
             .select("role", "fold", "family", "candidate", "cost", "train_n_correct", "train_n_queries",
                     "held_out_n_correct", "held_out_n_queries"))
    return (f"Recommendation per outer fold on {ds}", frame,
            "role pick: the candidate the procedure chose on the fold's training queries; best_single: the same "
            "among single techniques; family: each family's own best. `vpr recommend --format csv` prints it.")


ENTRIES = [
    Entry("recommendation-summary", "findings", "the recommended system, its honest accuracy against best-single, "
          "the selection optimism", summary, kind="text"),
    Entry("recommendation-folds", "findings", "each family's best candidate per outer fold", per_fold),
    Entry("recommendation-table", "findings", "the picks per outer fold", fold_table, kind="table"),
]
