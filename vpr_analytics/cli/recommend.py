"""`vpr recommend`: which ensemble to deploy, its accuracy estimated by nested cross-validation (docs/methods.md §14)."""

from __future__ import annotations

import json
import sys

import click

from ..analytics.recommend import to_dict
from ..runs.recommend import fold_rows, run_recommend, summary_row
from ..settings import RecommendSettings
from .common import Context, _json_value, emit, format_option, note, pass_ctx, require_dataset
from .options import dataset_option, option, save_option, settings_options

FOLD_COLUMNS = ["fold", "role", "candidate", "cost", "train_n_correct", "held_out_n_correct", "held_out_n_queries"]


def _clean(value: object) -> object:
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    return _json_value(value)


@click.command("recommend")
@dataset_option(help="Dataset id to recommend for (and evaluate on).")
@option("--train-dataset", "train_dataset", default=None,
        help="Select and fit on every query of this dataset instead, and evaluate on --dataset (same technique ids).")
@settings_options(RecommendSettings)
@save_option("Write the recommendation to the lake (tables recommendations, recommend_folds) for the report.")
@format_option
@pass_ctx
def recommend_command(ctx: Context, dataset: str, train_dataset: str | None, settings: RecommendSettings, save: bool,
                      fmt: str) -> None:
    """Which system to deploy: the best candidate ensemble under a cost budget, its accuracy estimated by nested cross-validation against the best single technique.

    Candidates: each technique, fusion of every 2- and 3-subset, the five voting schemes over
    all techniques, calibrated selection (argmax) over every 2- and 3-subset, SwitchHit over every 3-subset with each member as primary, SwitchFuse (the
    units file) and MPF. Per outer fold the candidate with the most correct training queries
    (ties: lower cost, then name) decides the held-out fold; trained candidates are fitted on
    the training queries only. Reported: per fold the pick, the pooled held-out accuracy of the
    procedure and of best-single (Wilson 95 %), McNemar between them, the final pick fitted on
    every query with its in-sample accuracy, and the optimism (in-sample minus honest).
    --format json gives every figure under a named field (README "vpr recommend"); csv the
    per-fold rows (with --train-dataset, the summary row of the table recommendations). See docs/methods.md §14.

    Example: vpr recommend -d spedtest --max-cost 3
    """
    ds = require_dataset(ctx, dataset)
    train = require_dataset(ctx, train_dataset) if train_dataset else None
    rec = run_recommend(ctx.engine, ctx.lake, ds, settings, train_dataset=train, save=save, wait=not ctx.no_wait)
    doc = to_dict(rec)
    for text in rec.notes:
        note(text)
    if fmt == "json":
        sys.stdout.write(json.dumps(_clean(doc), indent=2) + "\n")
        return
    rows = fold_rows(rec).drop("dataset", "train_dataset", "created_at")
    if fmt == "csv":  # the per-fold rows; a transfer has no folds: its one summary row
        emit(summary_row(rec).drop("created_at") if rec.transfer else rows, fmt)
        return
    r, b, m, f = doc["recommended"], doc["best_single"], doc["mcnemar"], doc["final_pick"]
    where = f"{ds}" if not rec.transfer else f"{ds}, selected and fitted on {rec.train_dataset}"
    click.echo(click.style(f"Recommendation for {where} ({doc['n_candidates']} candidates, "
                           f"{rec.n_queries} queries)", bold=True))
    click.echo(f"  deploy: {f['candidate']} ({f['family']}, runs at most {f['cost']} technique(s) per query)")
    honest = "pooled held-out" if not rec.transfer else f"on {ds}"
    click.echo(f"  honest accuracy ({honest}): {r['held_out_accuracy']:.4f} "
               f"[{r['held_out_accuracy_low']:.4f}, {r['held_out_accuracy_high']:.4f}] "
               f"({r['held_out_n_correct']}/{rec.n_queries})")
    click.echo(f"  best-single procedure (final pick {b['final_pick']}): {b['held_out_accuracy']:.4f} "
               f"[{b['held_out_accuracy_low']:.4f}, {b['held_out_accuracy_high']:.4f}] "
               f"({b['held_out_n_correct']}/{rec.n_queries})")
    click.echo(f"  McNemar: N_sf {m['n_first_only']}, N_fs {m['n_second_only']}, Z {m['z']:.2f}, "
               f"p {m['p_value']:.4g} ({'significant' if m['significant'] else 'not significant'} at 0.05)")
    opt_q = f", {doc['optimism_queries']} queries" if doc["optimism_queries"] is not None else ""
    click.echo(f"  in-sample accuracy of the pick on {rec.train_dataset}: {f['in_sample_accuracy']:.4f} "
               f"({f['in_sample_n_correct']}/{f['in_sample_n_queries']}); optimism "
               f"{doc['optimism_accuracy']:+.4f}{opt_q}")
    if not rows.is_empty():
        emit(rows.filter(rows["role"] != "family"), fmt, title="Per outer fold: the pick and best-single's",
             columns=FOLD_COLUMNS)


def register(group: click.Group) -> None:
    group.add_command(recommend_command)
