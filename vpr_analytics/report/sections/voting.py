"""Voting (thesis chapter 6, figs. 6.3-6.7): a radar of correct counts per scheme (the thesis's
performance bounds), the McNemar Z heat map between schemes, PR curves and the summary table,
all as `vpr vote` stored them (vote_summary, vote_pairs, pr_curves)."""

from __future__ import annotations

import polars as pl

from .. import charts, radar
from ..data import ReportData
from ..items import Entry

SECTION = ("voting", "Voting",
           "Techniques vote for references with their top-K ballots under plurality, Borda, Condorcet (Copeland "
           "fallback), contingent vote and instant runoff (docs/methods.md §6), plus weighted and adaptive variants.")
MAX_RUNS = 2  # voter sets shown per dataset


def _summary(data: ReportData, ds: str) -> pl.DataFrame | None:
    """vote_summary rows of the dataset's runs whose voters are all selected (at most MAX_RUNS)."""
    frame = data.rows("vote_summary", ds)
    if frame is None:
        return None
    if data.selected is not None:
        frame = frame.filter(pl.col("techniques").list.eval(pl.element().is_in(data.selected)).list.all())
    runs = frame["run"].unique().sort().to_list()[:MAX_RUNS]
    frame = frame.filter(pl.col("run").is_in(runs))
    return frame if frame.height else None


def _label(row: dict) -> str:
    return f"{row['n_voters']} voters, K = {row['top_k']}"


def _runs(summary: pl.DataFrame) -> list[dict]:
    return summary.unique("run", maintain_order=True).sort("run").to_dicts()


def correct_radar(data: ReportData, datasets: list[str]):  # noqa: ANN201
    frames, tops, lows = [], {}, {}
    for ds in datasets:
        summary = _summary(data, ds)
        if summary is None:
            continue
        runs = _runs(summary)
        short = [_label(r) for r in runs]
        labels = {r["run"]: (s if short.count(s) == 1 else f"{s} ({r['run']})") for r, s in zip(runs, short, strict=True)}
        frames.append(summary.select(pl.lit(ds).alias("dataset"), "scheme", "n_correct",
                                     pl.col("run").replace_strict(labels).alias("voters")))
        tops[ds] = float(summary["n_queries"].max())  # type: ignore[arg-type]
        lows[ds] = radar.radial_floor(float(summary["n_correct"].min()), tops[ds])  # type: ignore[arg-type]
    if not frames:
        return None
    frame = pl.concat(frames)
    geometry = radar.radar_geometry(frame, panel="dataset", axis="scheme", series="voters", value="n_correct",
                                    max_value=tops, min_value=lows)
    centres = ", ".join(f"{ds} {int(low)}" for ds, low in lows.items())
    return radar.radar(geometry, title="Correct queries per voting scheme", panel_title="Dataset",
                       axis_title="Scheme", series_title="Voters", value_title="Correct queries", value_format="d",
                       note=f"outer ring = all queries of the dataset; the centre is not 0 but {centres} "
                            "correct queries, so close counts stand apart; rings labelled")


def mcnemar_heatmap(data: ReportData, datasets: list[str]) -> list | None:
    (ds,) = datasets
    summary = _summary(data, ds)
    if summary is None:
        return None
    out = []
    for row in _runs(summary):
        pairs = data.rows("vote_pairs", ds, run=row["run"])
        if pairs is None:
            continue
        out.append(charts.heatmap(
            pairs.sort("first", "second"), row="first", col="second", value="z", diverging=True,
            title=f"McNemar Z between voting schemes on {ds}, {_label(row)}", row_title="First scheme",
            col_title="Second scheme", value_title="Z (first better > 0)",
            extra_tooltip=[("n_first_only", "quantitative", "only first right"),
                           ("n_second_only", "quantitative", "only second right"),
                           ("p_value", "quantitative", "exact p"), ("p_holm", "quantitative", "p_holm"),
                           ("significant", "nominal", "significant (p_holm < 0.05)")],
            note="each pair's two cells mirror each other; significance: exact p, Holm over the pairs "
                 "(docs/methods.md §7), in the tooltip"))
    return out or None


def pr(data: ReportData, datasets: list[str]) -> list | None:
    (ds,) = datasets
    summary = _summary(data, ds)
    if summary is None:
        return None
    out = []
    for row in _runs(summary):
        points = data.curves(ds, "voting", row["run"])
        if points is not None:
            out.append(charts.pr_curves(points, f"Voting on {ds}, {_label(row)}: PR curves",
                                        note="score: the winner's summed confidence / voters"))
    return out or None


def summary_table(data: ReportData, datasets: list[str]) -> list | None:
    (ds,) = datasets
    summary = _summary(data, ds)
    if summary is None:
        return None
    out = []
    for row in _runs(summary):
        frame = summary.filter(pl.col("run") == row["run"]).sort("scheme")
        frame = frame.select("scheme", "n_queries", "n_correct", "accuracy", "accuracy_low", "accuracy_high",
                             "auc_pr", "ep", "condorcet_winner_share")
        out.append((f"Voting on {ds}, {_label(row)}", frame, "voters: " + ", ".join(row["techniques"])))
    return out


ENTRIES = [
    Entry("voting-radar", "voting", "correct queries per voting scheme (vote_summary)", correct_radar,
          per_dataset=False),
    Entry("voting-mcnemar", "voting", "McNemar Z between voting schemes (vote_pairs)", mcnemar_heatmap),
    Entry("voting-pr", "voting", "PR curves of the voting schemes", pr),
    Entry("voting-table", "voting", "accuracy, AUC-PR and EP per voting scheme", summary_table, kind="table"),
]
