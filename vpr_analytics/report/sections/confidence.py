"""Confidence (docs/methods.md §12): how well each estimator predicts a correct match (AUC-PR
heat map, confidence_quality), reliability diagrams of the calibrated p for the three most
accurate techniques (confidence_reliability), and calibrated selection against SwitchHit on
the same ordered lists (selection_summary, switchhit_systems), all as the commands stored them."""

from __future__ import annotations

import json

import polars as pl

from ...settings.analyses import EVIDENCES
from .. import charts
from ..data import ReportData
from ..items import Entry

SECTION = ("confidence", "Confidence",
           "Whether a technique's top-1 match is right, predicted per query by four score statistics (top1, margin, "
           "ratio, zscore) and calibrated by cross-validation into p(q); calibrated selection answers with the "
           "technique of highest p (argmax) or the first with p > theta (cascade) (docs/methods.md §12).")
N_RELIABLE = 3  # techniques with a reliability diagram


def quality(data: ReportData, ds: str) -> pl.DataFrame | None:
    """The stored confidence table of `ds` (isotonic calibration when stored, else bins)."""
    frame = data.rows("confidence_quality", ds)
    if frame is None:
        return None
    frame = data.filter_techniques(frame, "technique")
    if frame.height == 0:
        return None
    calibration = "isotonic" if "isotonic" in frame["calibration"].to_list() else frame["calibration"][0]
    return frame.filter(pl.col("calibration") == calibration)


def auc_heatmap(data: ReportData, datasets: list[str]) -> list | None:
    (ds,) = datasets
    frame = quality(data, ds)
    if frame is None:
        return None
    return [charts.heatmap(frame, row="technique", col="estimator", value="auc_pr", row_title="Technique",
                           col_title="Estimator", value_title="AUC-PR",
                           title=f"AUC-PR of each confidence estimator predicting a correct match on {ds}",
                           extra_tooltip=[("auroc", "quantitative", "AUROC"), ("ece", "quantitative", "ECE"),
                                          ("brier", "quantitative", "Brier")],
                           note="labels: correct(q); scores: the raw estimator (docs/methods.md §12)")]


def reliability(data: ReportData, datasets: list[str]) -> list | None:
    (ds,) = datasets
    frame = quality(data, ds)
    bins = data.rows("confidence_reliability", ds)
    if frame is None or bins is None:
        return None
    calibration = frame["calibration"][0]
    best = (frame.with_columns((pl.col("n_correct") / pl.col("n_queries")).alias("accuracy"))
            .group_by("technique").agg(pl.col("accuracy").first())
            .sort(["accuracy", "technique"], descending=[True, False])["technique"].head(N_RELIABLE).to_list())
    # each technique's estimator with the highest AUC-PR (ties: the order top1, margin, ratio, zscore)
    order = {e: i for i, e in enumerate(EVIDENCES)}
    picks = (frame.filter(pl.col("technique").is_in(best)).with_columns(
        pl.col("estimator").replace_strict(order, return_dtype=pl.Int32).alias("_e"))
        .sort(["technique", "auc_pr", "_e"], descending=[False, True, False])
        .group_by("technique", maintain_order=True).first().select("technique", "estimator"))
    shown = (bins.filter(pl.col("calibration") == calibration).join(picks, on=["technique", "estimator"])
             .with_columns(pl.format("{} ({})", "technique", "estimator").alias("series")).sort("series", "bin"))
    if shown.height == 0:
        return None
    return [charts.reliability(shown, f"Reliability of the {calibration} calibration on {ds}: the "
                                      f"{len(best)} most accurate techniques, each with its best estimator",
                               note="marker label: queries in the bin; dashed: perfect calibration")]


def against_switchhit(data: ReportData, datasets: list[str]) -> list | None:
    (ds,) = datasets
    runs = data.rows("selection_runs", ds)
    summary = data.rows("selection_summary", ds)
    if runs is None or summary is None:
        return None
    sh_runs = data.rows("switchhit_runs", ds)
    sh_systems = data.rows("switchhit_systems", ds)
    sh_decisions = data.rows("switchhit_decisions", ds)
    rows = []
    for run in runs.sort("created_at", descending=True).iter_rows(named=True):
        techniques = list(run["techniques"])
        own = summary.filter(pl.col("run") == run["run"]).sort("position")
        if own.height == 0 or (data.selected is not None and not set(techniques) <= set(data.selected)):
            continue  # an --all-combinations run has no summary
        config = json.loads(run["config"])
        head = own.row(0, named=True)
        oracle = own.filter(pl.col("system") == "oracle").row(0, named=True)
        best = own.filter(pl.col("system") == head["best_member"]).row(0, named=True)
        label = ",".join(techniques)
        rows.append({"techniques": label, "system": f"{head['system']} ({config['estimator']}, "
                                                    f"{config['calibration']})",
                     "n_correct": head["n_correct"], "accuracy": head["accuracy"], "cost": head["cost"],
                     "oracle_gain_share": head["oracle_gain_share"], "best_member": head["best_member"],
                     "best_member_n_correct": best["n_correct"], "oracle_n_correct": oracle["n_correct"],
                     "p_value": head["p_value"], "significant": head["significant"]})
        if sh_runs is None or sh_systems is None or sh_decisions is None:
            continue
        for sh in sh_runs.filter(pl.col("techniques") == techniques).sort("created_at", descending=True).head(1) \
                .iter_rows(named=True):
            me = sh_systems.filter((pl.col("run") == sh["run"]) & (pl.col("system") == "switchhit"))
            member = sh_systems.filter((pl.col("run") == sh["run"]) & (pl.col("system") == head["best_member"]))
            if me.height == 0 or member.height == 0:
                continue
            m, b = me.row(0, named=True), member.row(0, named=True)
            gap = oracle["n_correct"] - best["n_correct"]
            cost = sh_decisions.filter(pl.col("run") == sh["run"])["techniques_run"].mean()
            rows.append({"techniques": label, "system": "switchhit (docs/methods.md §4 defaults)"
                         if json.loads(sh["config"]).get("calibration") != "isotonic" else "switchhit (isotonic)",
                         "n_correct": m["n_correct"], "accuracy": m["accuracy"], "cost": cost,
                         "oracle_gain_share": (m["n_correct"] - best["n_correct"]) / gap if gap else float("nan"),
                         "best_member": head["best_member"], "best_member_n_correct": best["n_correct"],
                         "oracle_n_correct": oracle["n_correct"], "p_value": b["p_value"],
                         "significant": b["significant"]})
    if not rows:
        return None
    table = pl.DataFrame(rows).unique(subset=["techniques", "system"], keep="first", maintain_order=True)
    return [(f"Calibrated selection vs SwitchHit on {ds} (McNemar against the best member)", table,
             "oracle_gain_share = (accuracy - best member) / (oracle - best member); SwitchHit's p is its "
             "stored McNemar test against that member (Holm over its members).")]


ENTRIES = [
    Entry("confidence-auc", "confidence", "AUC-PR of each confidence estimator per technique (confidence_quality)",
          auc_heatmap),
    Entry("confidence-reliability", "confidence", "reliability diagrams of the calibrated p (confidence_reliability)",
          reliability),
    Entry("selection-vs-switchhit", "confidence", "calibrated selection against SwitchHit on the same lists",
          against_switchhit, kind="table"),
]
