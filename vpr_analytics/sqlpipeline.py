"""Multi-step analyses as one pipeline of named SQL steps, run as CTEs of one query.

An analysis adds named steps to a `Pipeline` (`engine.pipeline("evidence")`): each step is a
statistic of sql/ with its parameters, or an in-memory frame. A statistic's declared inputs
(`-- input: name (cols)`, vpr_analytics/sqlfiles.py) are bound to earlier steps, by default
the step of the same name, or as `inputs={"input": step}` says; a step that leaves a declared
input unbound, or binds one the file does not declare, is refused when it is added.

    with engine.pipeline("evidence") as p:
        p.frame("evidence_training", training)
        p.step("evidence_values", "evidence/values", dataset=ds, evidence="top1")
        p.step("evidence_calibration", "evidence/calibration")
        calibration, = p.fetch("evidence_calibration")

`fetch(*names)` runs what the named steps need as few queries as it can: each wanted step is
one statement `WITH <the steps it needs> <its own SQL>`; a step that two or more of the
wanted steps need (or that was added with `materialise=True`, for steps later fetches reuse)
is computed once into a temporary table first. Parameters are renamed per step (`$n` of step
`recall_5` is bound as `$recall_5__n`), so two steps of one statistic never share a value.

Debug mode (`Pipeline(debug=True)`, `VPR_SQL_DEBUG=1`, or `vpr --debug`: `engine.debug`) materialises every
step on its own, in order, and logs each with its row count, its columns and its SQL (logger
`vpr_analytics.sql`), and checks that each input has the columns the consumer declares; the
results are the same. Temporary names are `vpr__<pipeline>_<n>_<step>`, dropped on close().
"""

from __future__ import annotations

import itertools
import logging
import os
import re
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import polars as pl
import pyarrow as pa

from . import sqlfiles
from .errors import VprError

log = logging.getLogger("vpr_analytics.sql")

DEBUG_ENV = "VPR_SQL_DEBUG"
TEMP_PREFIX = "vpr__"
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
_LEADING_WITH = re.compile(r"^\s*with\s", re.IGNORECASE)
_COUNTER = itertools.count(1)


class StepEngine(Protocol):
    """What a pipeline needs of an engine: the primitives of vpr_analytics.engine.Engine."""

    debug: bool

    def relation_names(self) -> frozenset[str]: ...
    def _render(self, stat: sqlfiles.SqlFile, text: str, renames: dict[str, str]) -> str: ...
    def _alias(self, name: str, table: str) -> str: ...
    def _execute(self, what: str, text: str, duckdb_text: str, params: dict[str, Any]) -> pa.Table: ...
    def _create(self, table: str, what: str, text: str, duckdb_text: str, params: dict[str, Any], *,
                count: bool = False) -> int | None: ...
    def _put(self, table: str, data: pa.Table) -> None: ...
    def _columns(self, table: str) -> tuple[str, ...]: ...
    def _drop(self, table: str) -> None: ...


def debug_mode() -> bool:
    """Whether pipelines run step by step ($VPR_SQL_DEBUG set to anything but '' or '0')."""
    return os.environ.get(DEBUG_ENV, "") not in ("", "0")


@dataclass
class _Step:
    name: str
    stat: sqlfiles.SqlFile | None  # None: an in-memory frame
    params: dict[str, Any] = field(default_factory=dict)
    bindings: dict[str, str] = field(default_factory=dict)  # declared input -> step name
    materialise: bool = False
    table: str | None = None  # the temporary table holding the step, once computed
    columns: tuple[str, ...] | None = None  # known once materialised (or for a frame)


class Pipeline:
    """Named SQL steps over one engine, composed into CTE queries (see the module docstring)."""

    def __init__(self, engine: StepEngine, name: str, *, debug: bool | None = None):
        if not _NAME.match(name):
            raise VprError(f"pipeline name {name!r}: lower-case letters, digits and '_' only")
        self.engine = engine
        self.name = name
        self.debug = (debug_mode() or engine.debug) if debug is None else debug
        if self.debug and not log.hasHandlers():  # $VPR_SQL_DEBUG alone: show the steps on stderr
            handler = logging.StreamHandler()
            handler.setFormatter(logging.Formatter("%(name)s: %(message)s"))
            log.addHandler(handler)
            log.setLevel(logging.INFO)
        self._id = f"{TEMP_PREFIX}{name}_{next(_COUNTER)}"
        self._steps: dict[str, _Step] = {}
        self._tables: list[str] = []

    # -- building ------------------------------------------------------------------------------

    def _new_name(self, name: str) -> None:
        if not _NAME.match(name):
            raise VprError(f"pipeline {self.name}: step name {name!r}: lower-case letters, digits and '_' only")
        if name in self._steps:
            raise VprError(f"pipeline {self.name}: a step is already named {name!r}")
        if name in self.engine.relation_names():
            raise VprError(f"pipeline {self.name}: step name {name!r} is a lake table or derived view")

    def has(self, name: str) -> bool:
        """Whether the pipeline has a step (or frame) `name`."""
        return name in self._steps

    def fresh(self, prefix: str) -> str:
        """An unused step name and name prefix: `prefix`, else `prefix_2`, `prefix_3`, ... (a step
        added again; a name counts as used when a step has it or starts with it and `_`, since
        callers build their steps' names from it, as instant runoff does per round)."""
        name, n = prefix, 1
        while name in self._steps or any(step.startswith(f"{name}_") for step in self._steps):
            n += 1
            name = f"{prefix}_{n}"
        return name

    def frame(self, name: str, data: pl.DataFrame | pa.Table) -> str:
        """Add an in-memory table as the step `name` (for statistics that declare it as input)."""
        self._new_name(name)
        arrow = data.to_arrow() if isinstance(data, pl.DataFrame) else data
        table = f"{self._id}_{len(self._steps)}_{name}"
        self.engine._put(table, arrow)
        self._tables.append(table)
        self._steps[name] = _Step(name, None, table=table, columns=tuple(arrow.column_names))
        if self.debug:
            log.info("pipeline %s: frame %s: %d rows, columns %s", self.name, name, arrow.num_rows,
                     ", ".join(arrow.column_names))
        return name

    def step(self, name: str, statistic: str | sqlfiles.SqlFile, *, inputs: Mapping[str, str] | None = None,
             materialise: bool = False, **params: Any) -> str:
        """Add the statistic `statistic` (the name of a file of sql/, or a loaded SqlFile) as the
        step `name`, with `params`; returns `name`.

        Each declared input is bound to the step `inputs[input]`, else to the step of the same
        name. `materialise=True` computes the step once into a temporary table when first
        needed (for a step that later fetches read again)."""
        self._new_name(name)
        stat = statistic if isinstance(statistic, sqlfiles.SqlFile) else sqlfiles.load(statistic)
        statistic = stat.name
        stat.check_params(params)
        given = dict(inputs or {})
        extra = sorted(set(given) - set(stat.inputs))
        if extra:
            raise VprError(f"pipeline {self.name}, step {name}: {statistic} declares no input {extra}; "
                           f"it declares {sorted(stat.inputs) or 'none'}")
        bindings = {}
        for needed in stat.inputs:
            source = given.get(needed, needed)
            if source not in self._steps:
                raise VprError(f"pipeline {self.name}, step {name}: input {needed} of {statistic} is bound to "
                               f"no step (add a step or frame named {source!r}, or pass inputs={{{needed!r}: ...}})")
            bindings[needed] = source
            have = self._steps[source].columns
            lacking = [c for c in stat.inputs[needed] if have is not None and c not in have]
            if lacking:
                raise VprError(f"pipeline {self.name}, step {name}: input {needed} (step {source}) lacks "
                               f"column(s) {lacking} that {statistic} declares")
        self._steps[name] = _Step(name, stat, dict(params), bindings, materialise or self.debug)
        if self.debug:
            self._materialise(name)
        return name

    # -- running -------------------------------------------------------------------------------

    def _needs(self, name: str, cut: set[str] | frozenset[str] = frozenset()) -> list[str]:
        """The steps `name` reads, transitively, that are not in a table yet (nor in `cut`), in
        step order (`name` itself last)."""
        seen: set[str] = set()

        def visit(n: str) -> None:
            if n in seen or self._steps[n].table is not None or (n in cut and n != name):
                return
            seen.add(n)
            for source in self._steps[n].bindings.values():
                visit(source)
        visit(name)
        return [n for n in self._steps if n in seen]

    def _statement(self, name: str) -> tuple[str, str, dict[str, Any]]:
        """(text in the engine's dialect, the same in DuckDB's, parameters) of the step `name`
        with every step it needs as a CTE before its own SQL."""
        engine = self.engine
        step = self._steps[name]
        if step.table is not None:
            text = f"SELECT * FROM {step.table}"
            return text, text, {}
        needed = self._needs(name)
        params: dict[str, Any] = {}
        ctes: list[tuple[str, str]] = []  # (dialect text, duckdb text) of each CTE
        bound: set[str] = set()
        for n in needed:
            s = self._steps[n]
            assert s.stat is not None
            for source in s.bindings.values():
                src = self._steps[source]
                if src.table is not None and source not in bound:
                    bound.add(source)
                    ctes.append((engine._alias(source, src.table), f"{source} AS (SELECT * FROM {src.table})"))
            renames = {p: f"{n}__{p}" for p in s.stat.params}
            params.update({renames[p]: v for p, v in s.params.items()})
            duck = sqlfiles.rename_params(s.stat.text, renames)
            native = engine._render(s.stat, duck, renames)
            aliases = [(i, src) for i, src in s.bindings.items() if i != src]
            if aliases:  # the statistic's own name for an input bound to a differently named step
                wrap = ", ".join(f"{i} AS (SELECT * FROM {src})" for i, src in aliases)
                duck, native = _prepend(wrap, duck), _prepend(wrap, native)
            if n != name:
                ctes.append((f"{n} AS (\n{native}\n)", f"{n} AS (\n{duck}\n)"))
            else:
                own_native, own_duck = native, duck
        head_native = ",\n".join(c[0] for c in ctes)
        head_duck = ",\n".join(c[1] for c in ctes)
        return (_prepend(head_native, own_native) if ctes else own_native,
                _prepend(head_duck, own_duck) if ctes else own_duck, params)

    def _materialise(self, name: str) -> None:
        """Compute the step `name` (and what it needs) into a temporary table."""
        for n in self._needs(name)[:-1]:
            if self._steps[n].materialise:
                self._materialise(n)
        step = self._steps[name]
        if step.table is not None:
            return
        text, duck, params = self._statement(name)
        table = f"{self._id}_{list(self._steps).index(name)}_{name}"
        what = f"pipeline {self.name}, step {name} ({step.stat.name if step.stat else 'frame'})"
        start = time.perf_counter()
        rows = self.engine._create(table, what, text, duck, params, count=self.debug)
        self._tables.append(table)
        step.table = table
        if self.debug:
            step.columns = self.engine._columns(table)
            self._check_columns(name)
            log.info("%s: %s rows in %.3fs, columns %s\n%s", what, rows, time.perf_counter() - start,
                     ", ".join(step.columns), text)

    def _check_columns(self, name: str) -> None:
        """Debug mode: every input of the step has the columns its statistic declares."""
        step = self._steps[name]
        assert step.stat is not None
        for needed, source in step.bindings.items():
            have = self._steps[source].columns
            lacking = [c for c in step.stat.inputs[needed] if have is not None and c not in have]
            if lacking:
                raise VprError(f"pipeline {self.name}, step {name}: input {needed} (step {source}) lacks "
                               f"column(s) {lacking} that {step.stat.name} declares")

    def fetch_arrow(self, *names: str) -> list[pa.Table]:
        """The named steps' results as Arrow tables, computed as described in the module docstring."""
        unknown = [n for n in names if n not in self._steps]
        if unknown:
            raise VprError(f"pipeline {self.name} has no step {unknown[0]!r}; it has: {', '.join(self._steps)}")
        # from the last step back: a step two of the wanted steps (or of the steps already chosen
        # for a table) read goes into a table first, so each is computed once
        chosen: set[str] = set()
        for m in reversed(self._steps):
            step = self._steps[m]
            if step.table is not None or step.stat is None:
                continue
            roots = set(names) | chosen
            uses = sum(1 for r in roots if m in self._needs(r, chosen))
            if uses > 1 or (uses and step.materialise):
                chosen.add(m)
        for m in self._steps:  # producers first
            if m in chosen:
                self._materialise(m)
        out = []
        for n in names:
            text, duck, params = self._statement(n)
            label = self._steps[n].stat.name if self._steps[n].stat else "frame"  # type: ignore[union-attr]
            out.append(self.engine._execute(f"pipeline {self.name}, step {n} ({label})", text, duck, params))
        return out

    def fetch(self, *names: str) -> list[pl.DataFrame]:
        """The named steps' results as polars DataFrames (a list, in the order named)."""
        return [to_polars(t) for t in self.fetch_arrow(*names)]

    def fetch_one(self, name: str) -> pl.DataFrame:
        """The step `name`'s result as a polars DataFrame."""
        return self.fetch(name)[0]

    def close(self) -> None:
        """Drop every temporary table and frame of the pipeline."""
        for table in reversed(self._tables):
            self.engine._drop(table)
        self._tables.clear()
        self._steps.clear()

    def __enter__(self) -> Pipeline:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def to_polars(table: pa.Table) -> pl.DataFrame:
    """An engine's Arrow result as a polars DataFrame (a column type polars cannot read is a VprError)."""
    try:
        frame = pl.from_arrow(table)
    except (pl.exceptions.PolarsError, pa.ArrowException) as exc:  # e.g. INTERVAL or UNION columns
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise VprError(f"the query result has a column type polars cannot read: {first}") from None
    assert isinstance(frame, pl.DataFrame)
    return frame


def _prepend(ctes: str, text: str) -> str:
    """`text` with the CTE definitions `ctes` before its own: merged into its WITH clause
    when it has one (its ORDER BY then stays the outermost), else as a new one."""
    match = _LEADING_WITH.match(text)
    if match:
        return f"WITH {ctes},\n{text[match.end():]}"
    return f"WITH {ctes}\n{text}"
