"""Findings, the report's first section: per dataset, the best single technique with its
interval, each ensemble family's best system against it in one plain sentence (delta, Z,
p_holm), a dot-and-whisker chart of every system's accuracy with its Wilson interval, and
the leaderboard (docs/methods.md §7, §14). Everything shown comes from the stored leaderboard
(the result table `vpr leaderboard` and `vpr pipeline` write); when systems were stored or
replaced since, the report says so and which command brings it up to date."""

from __future__ import annotations

import polars as pl

from ...analytics.leaderboard import COLUMNS, ENSEMBLE_FAMILIES, TECHNIQUE
from ...display import format_float
from .. import charts
from ..data import ReportData
from ..items import Entry, Line
from . import recommendation

SECTION = ("findings", "Findings",
           "The recommendation (which system to deploy, estimated by nested cross-validation: docs/methods.md §14), "
           "then every system the lake holds for the dataset (each technique, each stored run of SwitchHit, SwitchFuse, "
           "fusion and voting) against the best single technique: McNemar's exact binomial p, Holm-corrected over "
           "the leaderboard's rows (p_holm), decides \"significant\"; accuracies carry 95 % Wilson intervals "
           "(docs/methods.md §7, §14).")
FAMILY_NAMES = {"switchhit": "SwitchHit", "switchfuse": "SwitchFuse", "fusion": "Fusion", "voting": "Voting"}
MAX_CHART_ROWS = 60  # systems drawn; beyond, every technique and the best of each family
PER_FAMILY = 10
TABLE_COLUMNS = ["system", "family", "run_id", "n_correct", "accuracy", "accuracy_low", "accuracy_high", "cost",
                 "delta_queries", "z", "p", "p_holm", "significant"]


def board(data: ReportData, ds: str) -> pl.DataFrame | None:
    """The dataset's stored leaderboard in board order (None when `vpr leaderboard` has not stored one)."""
    stored = data.rows("leaderboard", ds)
    if stored is None:
        if data.techniques(ds):
            data.note(f"{ds}: no stored leaderboard, so no findings: run `vpr leaderboard -d {ds}` (or `vpr pipeline`)")
        return None
    _check_fresh(data, ds, stored)
    return stored.sort("position").select(COLUMNS)


def _check_fresh(data: ReportData, ds: str, stored: pl.DataFrame) -> None:
    """A note when the stored leaderboard lists other systems than the lake now holds."""
    listed = stored.select("family", "system", pl.col("run_id").fill_null("")).unique()
    now = data.stored_runs(ds)
    new = now.join(listed, on=["family", "system", "run_id"], how="anti")
    gone = listed.join(now, on=["family", "system", "run_id"], how="anti")
    if new.height or gone.height:
        parts = ([f"{new.height} system run(s) stored since (e.g. {new['system'][0]})"] if new.height else []) + \
                ([f"{gone.height} no longer stored (e.g. {gone['system'][0]})"] if gone.height else [])
        data.note(f"{ds}: the stored leaderboard is out of date: {'; '.join(parts)}; run `vpr leaderboard -d {ds}` "
                  "to bring the findings up to date")


def family_order(families: list[str]) -> list[str]:
    """Ensemble families in display order: ENSEMBLE_FAMILIES first, any other after, by name."""
    present = [f for f in dict.fromkeys(families) if f != TECHNIQUE]
    return [f for f in ENSEMBLE_FAMILIES if f in present] + sorted(f for f in present if f not in ENSEMBLE_FAMILIES)


def best_per_family(frame: pl.DataFrame) -> pl.DataFrame:
    """The first (best) row of each ensemble family of a sorted leaderboard, families in display order."""
    families = family_order(frame["family"].to_list())
    firsts = frame.filter(pl.col("family") != TECHNIQUE).group_by("family", maintain_order=True).first()
    order = pl.DataFrame({"family": families, "_order": list(range(len(families)))},
                         schema={"family": pl.String, "_order": pl.Int64})
    return firsts.join(order, on="family").sort("_order").drop("_order").select(frame.columns)


def describe(row: dict) -> str:
    """A system in words: 'plurality of 10 techniques', 'SwitchHit netvlad > amosnet > cohog', ..."""
    system, family = row["system"], row["family"]
    n = row["n_techniques"] if row["n_techniques"] is not None else "several"  # rows stored before it was
    if family == "voting":
        return f"{system} of {n} techniques"
    if system.startswith("switchhit:"):
        return "SwitchHit " + " > ".join(system.split(":", 1)[1].split("+"))
    if system == "switchhit_union":
        return f"SwitchHit on the union of the SwitchFuse units ({n} techniques)"
    if system.startswith("switchhit_"):
        return f"SwitchHit on the unit {system.split('_', 1)[1]} ({n} techniques)"
    if system == "switchfuse":
        return f"SwitchFuse ({n} techniques)"
    if system == "mpf":
        return f"MPF (the best {n} techniques of the training folds fused)"
    if system == "fuse_all":
        return f"fusion of the SwitchFuse units' {n} techniques"
    if system.startswith("fuse:"):
        members = system.split(":", 1)[1].split("+")
        return f"fusion of {', '.join(members)}" if len(members) <= 3 else f"fusion of {len(members)} techniques"
    return f"{system} ({n} techniques)" if n else system


def _stats(row: dict) -> str:
    return f"Z = {row['z']:.2f}, p = {format_float(row['p'], 2)}, p_holm = {format_float(row['p_holm'], 2)}"


def family_line(row: dict, reference: str) -> Line:
    """The verdict on a family's best system against the reference, in one sentence."""
    name = FAMILY_NAMES.get(row["family"], row["family"])
    who, d = describe(row), int(row["delta_queries"])
    attrs = {"family": row["family"], "system": row["system"], "run": row["run_id"], "p-holm": repr(row["p_holm"])}
    if d > 0 and row["significant"]:
        verdict = "beats"
        text = (f"{name}: {who} beats {reference} by {d} queries ({row['accuracy']:.3f} vs "
                f"{row['accuracy'] - row['delta']:.3f}; {_stats(row)}).")
    elif d > 0:
        verdict = "not-significant"
        text = (f"{name}: no system beats {reference} significantly; the best, {who}, gets {d} more queries right "
                f"({_stats(row)}).")
    elif d == 0:
        verdict = "ties"
        text = (f"{name}: no system beats {reference}; the best, {who}, ties with it ({row['n_correct']} queries; "
                f"{_stats(row)}).")
    else:
        verdict = "loses-significantly" if row["significant"] else "loses"
        text = (f"{name}: no system beats {reference}; the best, {who}, gets {-d} queries fewer "
                f"({_stats(row)}{': significantly fewer' if row['significant'] else ''}).")
    return Line(text, {**attrs, "verdict": verdict})


def summary(data: ReportData, datasets: list[str]) -> tuple[str, list[Line]] | None:
    (ds,) = datasets
    frame = board(data, ds)
    if frame is None:
        return None
    ref = frame.filter((pl.col("family") == TECHNIQUE) & (pl.col("system") == pl.col("reference"))).row(0, named=True)
    reference = ref["system"]
    tied = frame.filter((pl.col("family") == TECHNIQUE) & (pl.col("n_correct") == ref["n_correct"])
                        & (pl.col("system") != reference))["system"].to_list()
    lines = [Line(f"Best single technique: {reference}, {ref['n_correct']} of {ref['n_queries']} queries right "
                  f"(accuracy {ref['accuracy']:.3f}, 95 % Wilson interval {ref['accuracy_low']:.3f}-"
                  f"{ref['accuracy_high']:.3f})" + (f"; tied with {', '.join(tied)} (ties go to the lower id)."
                                                    if tied else "."),
                  {"family": TECHNIQUE, "system": reference, "verdict": "reference"})]
    best = best_per_family(frame)
    lines += [family_line(row, reference) for row in best.iter_rows(named=True)]
    winners = best.filter((pl.col("delta_queries") > 0) & pl.col("significant"))
    if best.is_empty():
        lines.append(Line(f"No ensemble run is stored for {ds} yet (vpr pipeline runs them all).",
                          {"verdict": "none-stored"}))
    elif winners.is_empty():
        lines.append(Line(f"No ensemble beats {reference} significantly.", {"verdict": "no-ensemble-beats"}))
    else:
        names = ", ".join(describe(r) for r in winners.iter_rows(named=True))
        lines.append(Line(f"Significantly better than {reference} (p_holm < 0.05): {names}.",
                          {"verdict": "ensembles-beat"}))
    n_runs = frame.filter(pl.col("family") != TECHNIQUE).height
    return (f"Findings on {ds}: {frame.height} systems ({n_runs} ensemble runs), Holm over {frame.height - 1} "
            f"comparisons with {reference}", lines)


def _labels(frame: pl.DataFrame) -> list[str]:
    """Unique display names: the system, with its run id when a name repeats, shortened."""
    names = frame["system"].to_list()
    runs = frame["run_id"].to_list()
    out = []
    for name, run in zip(names, runs, strict=True):
        label = name if len(name) <= 36 else name[:35] + "…"
        if names.count(name) > 1:
            label += f" [{run[:14]}]"
        out.append(label)
    return out


def intervals(data: ReportData, datasets: list[str]):  # noqa: ANN201 - an altair chart
    (ds,) = datasets
    frame = board(data, ds)
    if frame is None:
        return None
    note = None
    if frame.height > MAX_CHART_ROWS:
        keep = (frame.with_row_index("_row").filter(
            (pl.col("family") == TECHNIQUE) | (pl.int_range(pl.len()).over("family") < PER_FAMILY)))
        note = (f"{frame.height} systems: showing every technique and the best {PER_FAMILY} of each family "
                f"({keep.height}); the table has them all")
        frame = keep.drop("_row")
    shown = frame.with_columns(pl.Series("label", _labels(frame)),
                               ((pl.col("family") == TECHNIQUE) & (pl.col("system") == pl.col("reference")))
                               .alias("is_reference"))
    reference = frame["reference"][0]
    subtitle = f"diamond and dashed line: {reference}, the best single technique; bars: 95 % Wilson intervals"
    return charts.accuracy_intervals(shown, f"Accuracy of every system on {ds}",
                                     note="; ".join(n for n in (subtitle, note) if n))


def table(data: ReportData, datasets: list[str]) -> tuple[str, pl.DataFrame, str] | None:
    (ds,) = datasets
    frame = board(data, ds)
    if frame is None:
        return None
    reference = frame["reference"][0]
    return (f"Leaderboard of {ds}", frame.select(TABLE_COLUMNS),
            f"Sorted by accuracy, cost (techniques run per query), name. delta_queries, z, p, p_holm: against "
            f"{reference}, the best single technique (z > 0: the system is better); significant = p_holm < 0.05. "
            "`vpr leaderboard` prints the same table.")


ENTRIES = [
    *recommendation.ENTRIES,  # the Findings open with the recommendation
    Entry("findings-summary", "findings", "the verdicts against the best single technique (leaderboard)", summary,
          kind="text"),
    Entry("findings-intervals", "findings", "accuracy of every system with its 95 % Wilson interval", intervals),
    Entry("leaderboard-table", "findings", "the leaderboard: every system against the best single technique", table,
          kind="table"),
]
