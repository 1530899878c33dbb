"""`vpr sql` (ad hoc SQL over the lake's views) and `vpr datasets` (what the lake holds)."""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import VprError
from ..readonly import check_read_only
from .common import Context, emit, format_option, pass_ctx
from .options import option


@click.command("sql")
@click.argument("query", required=False)
@option("--file", "sql_file", type=click.Path(path_type=Path), help="Read the query from a .sql file.")
@option("--allow-external", is_flag=True,
              help="Let the query read files outside the lake (read_csv of other files, ...); it never lets it write.")
@format_option
@pass_ctx
def sql_command(ctx: Context, query: str | None, sql_file: Path | None, allow_external: bool, fmt: str) -> None:
    """Run read-only SQL against views named after the lake's tables (scores, outcomes, ...).

    Only statements that read run (SELECT, WITH, VALUES, DESCRIBE, SHOW, SUMMARIZE, EXPLAIN,
    reporting PRAGMAs), as DuckDB's parser types them; COPY, ATTACH, CREATE, INSERT, SET,
    INSTALL, LOAD, CALL and the rest are refused before anything runs, so a .sql file from
    someone else cannot change the lake or write anywhere. Queries read only the lake's
    files unless --allow-external is given. The files a query reads are verified against
    the manifest's hashes first.
    """
    if (query is None) == (sql_file is None):
        raise VprError("give either a QUERY argument or --file q.sql")
    if sql_file is not None:
        try:
            query = sql_file.read_text()
        except OSError as exc:
            raise VprError(f"cannot read {sql_file}: {exc.strerror}") from None
        except UnicodeDecodeError as exc:
            raise VprError(f"cannot read {sql_file}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    assert query is not None
    reads = check_read_only(query)  # before the engine opens: nothing runs unless every statement reads
    engine = ctx.engine
    engine.verify_reads(reads)
    if not allow_external:
        engine.restrict_to_lake()
    emit(engine.query(query), fmt)


@click.command("datasets")
@format_option
@pass_ctx
def datasets_command(ctx: Context, fmt: str) -> None:
    """List the datasets in the lake with their names, sizes, GT protocol and techniques.

    `name` is the name the dataset was ingested under (its id is the slug of it). The GT
    protocol says how the GT was built: variant, tolerance n of "same index +- n", radius
    of a GT from positions, frame alignment.
    """
    frame = ctx.engine.query(
        """
        SELECT d.dataset, d.name, d.n_queries, d.n_refs, d.gt_kind, d.gt_variant, d.gt_tolerance, d.gt_radius,
               d.frame_aligned, d.source,
               (SELECT count(*) FROM ground_truth g WHERE g.dataset = d.dataset) AS n_gt_pairs,
               (SELECT string_agg(t.technique, ',' ORDER BY t.technique) FROM techniques t
                 WHERE t.dataset = d.dataset) AS techniques,
               d.ingested_at
        FROM datasets d ORDER BY d.dataset
        """
    )
    emit(frame, fmt)


def register(group: click.Group) -> None:
    group.add_command(sql_command)
    group.add_command(datasets_command)
