"""`vpr pipeline`: from a dataset name to its report (what `make report [DATASET=NAME]` runs).

The steps are library calls (vpr_analytics/pipeline.py): ingest, every analysis through the
functions its command calls (vpr_analytics/runs/), the leaderboard, then the report.
"""

from __future__ import annotations

from pathlib import Path

import click

from ..datasets.registry import DEFAULT_DATA_DIR, default_data_dir
from ..engine import Engine
from ..errors import VprError
from ..pipeline import bring_in, run_analyses
from ..slug import slugify
from .common import Context, note, pass_ctx
from .ingest import report
from .options import option


@click.command("pipeline")
@option("--dataset", "-d", "name", default=None,
        help="Dataset name (lake id, VPR-Bench or registry name); not needed with --sample.")
@option("--sample", is_flag=True,
        help="Use the embedded sample (VPR-Bench's Corridor, 10 techniques): no download, works offline.")
@option("--data-dir", type=click.Path(path_type=Path), default=None,
        help="Where the dataset's files are (a VPR-Bench tree, or the registry's image folders; default: "
             f"$VPR_DATA_DIR or {DEFAULT_DATA_DIR}).")
@option("--out", type=click.Path(path_type=Path), default=None, help="Report file (default: reports/NAME.html).")
@option("--techniques", "-t", "techniques", default=None,
        help="Comma-separated techniques to ingest and analyse (default: the ingest's defaults / all).")
@option("--switchhit", "switchhit", default=None,
        help="SwitchHit's ordered list A,B,C (default: netvlad,amosnet,cohog if present, else the 3 most accurate).")
@option("--reingest", is_flag=True,
        help="Ingest again, replacing what the lake holds for the dataset (needed when it came from elsewhere).")
@pass_ctx
def pipeline_command(ctx: Context, name: str | None, sample: bool, data_dir: Path | None, out: Path | None,
                     techniques: str | None, switchhit: str | None, reingest: bool) -> None:
    """Ingest (the embedded sample, a VPR-Bench tree or images), run every analysis and write the report of one dataset.

    Examples: vpr pipeline --sample (reports/corridor.html, offline);
    vpr pipeline --dataset corridor --data-dir VPRBENCH_ROOT --out reports/corridor.html
    """
    from ..ingest.sample import SAMPLE_DATASET
    from ..report.build import write_report

    if sample:
        if name is not None and slugify(name, "dataset") != SAMPLE_DATASET:
            raise VprError(f"--sample is dataset {SAMPLE_DATASET}; drop --dataset {name} or --sample")
        name = SAMPLE_DATASET
    if name is None:
        raise VprError("give --dataset NAME, or --sample for the embedded sample")
    ds = slugify(name, "dataset")
    wanted = [slugify(t.strip(), "technique") for t in (techniques or "").split(",") if t.strip()]
    lake = ctx.lake
    echo = lambda text: click.echo(text, err=True)  # noqa: E731 - progress goes to stderr
    ingested = bring_in(lake, name, data_dir or default_data_dir(), wanted, sample=sample, reingest=reingest,
                        note=note, echo=echo, wait=not ctx.no_wait)
    if ingested is not None:
        report(ingested)
    known = lake.partition_values("techniques", "technique", dataset=ds)
    if ds not in lake.partition_values("datasets", "dataset"):
        raise VprError(f"ingest did not put dataset {ds} into lake {ctx.lake_root}")
    missing = [t for t in wanted if t not in known]
    if missing:
        raise VprError(f"dataset {ds} has no technique {missing[0]!r}; it has: {', '.join(known)}")
    combo = [slugify(t.strip(), "technique") for t in switchhit.split(",")] if switchhit else None
    run_analyses(lake, ds, wanted or known, combo, note=note, echo=echo, wait=not ctx.no_wait)
    target = out or Path("reports") / f"{ds}.html"
    with Engine(ctx.lake_root) as engine:
        result = write_report(engine, lake, [ds], target, techniques=wanted or None)
    echo(f"pipeline: wrote {result.path} ({result.n_bytes / 1e6:.2f} MB; sections {', '.join(result.sections)})")
