"""The lake: Hive-partitioned Parquet tables under one folder, written atomically.

Layout: `<root>/<table>/<col>=<value>/.../part-0.parquet`, partition columns in the path
only. A `Transaction` builds every new partition in `<root>/.staging/<id>/` (same layout),
checks each table against data_schema/, and only then swaps partitions into place while
holding the lake's lock. Until `commit()` nothing under the table folders changes; an
exception before it leaves the lake exactly as it was.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
import sys
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from .errors import VprError
from .schema import TableSchema, all_schemas, schema

STAGING = ".staging"
TRASH = ".trash"
LOCK = ".lock"
DEFAULT_LAKE = "lake"


def default_root() -> Path:
    return Path(os.environ.get("VPR_LAKE") or DEFAULT_LAKE)


def partition_path(table: TableSchema, values: dict[str, str]) -> Path:
    """Relative folder of the partition given (a prefix of the partition columns)."""
    unknown = set(values) - set(table.partition_by)
    if unknown:
        raise VprError(f"table {table.name} is not partitioned by {sorted(unknown)}")
    parts = []
    for col in table.partition_by:
        if col not in values:
            break
        value = str(values[col])
        if not value or "/" in value or value in (".", "..") or "=" in value:
            raise VprError(f"{col} {value!r} cannot be a partition name")
        parts.append(f"{col}={value}")
    if len(parts) != len(values):
        raise VprError(f"table {table.name}: partition values must be a prefix of {table.partition_by}")
    return Path(table.name, *parts)


class Lake:
    def __init__(self, root: Path | str | None = None):
        self.root = Path(root) if root is not None else default_root()

    def exists(self) -> bool:
        return self.root.is_dir()

    def has_partition(self, table: str, **values: str) -> bool:
        return (self.root / partition_path(schema(table), values)).is_dir()

    def partition_values(self, table: str, column: str, **within: str) -> list[str]:
        """Values of partition column `column` present on disk (e.g. datasets of `scores`)."""
        folder = self.root / partition_path(schema(table), within)
        if not folder.is_dir():
            return []
        prefix = f"{column}="
        return sorted(p.name[len(prefix):] for p in folder.iterdir() if p.is_dir() and p.name.startswith(prefix))

    @contextlib.contextmanager
    def lock(self, *, wait: bool = True) -> Iterator[None]:
        """Exclusive lock serialising writers of this lake."""
        self.root.mkdir(parents=True, exist_ok=True)
        with open(self.root / LOCK, "a+") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                if not wait:
                    raise VprError(f"lake {self.root} is locked by another writer (pass no --no-wait to wait)") from None
                print(f"waiting for another writer to finish with lake {self.root} ...", file=sys.stderr)
                fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)

    def transaction(self, *, wait: bool = True) -> Transaction:
        return Transaction(self, wait=wait)

    def leftovers(self) -> list[Path]:
        """Staging and trash folders left by writers that died."""
        return [p for d in (STAGING, TRASH) if (self.root / d).is_dir() for p in (self.root / d).iterdir()]


class Transaction:
    """Stage table partitions, then commit them all at once (see module docstring).

    Use as a context manager: the body stages writes; leaving it normally commits, an
    exception discards the staging folder and re-raises.
    """

    def __init__(self, lake: Lake, *, wait: bool = True):
        self.lake = lake
        self.wait = wait
        self.id = f"{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        self.staging = lake.root / STAGING / self.id
        self._replace: set[Path] = set()
        self._written: set[Path] = set()
        self.rows: dict[str, int] = {}

    def __enter__(self) -> Transaction:
        self.staging.mkdir(parents=True, exist_ok=False)
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        try:
            if exc_type is None:
                self.commit()
        finally:
            shutil.rmtree(self.staging, ignore_errors=True)
            with contextlib.suppress(OSError):
                (self.lake.root / STAGING).rmdir()

    def replace(self, table: str, **values: str) -> None:
        """On commit, remove the partition `values` of `table` (whatever is staged for it)."""
        self._replace.add(partition_path(schema(table), values))

    def write(self, table: str, data: pa.Table | pl.DataFrame, *, origin: str = "",
              partition: dict[str, str] | None = None) -> None:
        """Check `data` against the table's schema and stage it, one file per partition.

        `partition` gives the values of all partition columns when `data` leaves them out
        (large tables: no per-row copy of a constant string).
        """
        spec = schema(table)
        arrow = data.to_arrow() if isinstance(data, pl.DataFrame) else data
        if partition is not None:
            if set(partition) != set(spec.partition_by):
                raise VprError(f"table {spec.name}: partition must give {list(spec.partition_by)}")
            rel = partition_path(spec, partition)
            arrow = spec.conform(arrow, origin=origin, constants=partition)
            self._write_file(spec, rel, arrow)
            return
        arrow = spec.conform(arrow, origin=origin)
        if not spec.partition_by:
            self._write_file(spec, Path(spec.name), arrow)
            return
        frame = pl.from_arrow(arrow.select(list(spec.partition_by)))
        assert isinstance(frame, pl.DataFrame)
        keys = frame.unique(maintain_order=True).rows()
        if len(keys) == 1:
            self._write_file(spec, partition_path(spec, dict(zip(spec.partition_by, keys[0], strict=True))), arrow)
            return
        full = pl.from_arrow(arrow)
        assert isinstance(full, pl.DataFrame)
        for part in full.partition_by(list(spec.partition_by), maintain_order=True):
            key = part.row(0, named=True)
            values = {c: key[c] for c in spec.partition_by}
            self._write_file(spec, partition_path(spec, values), part.to_arrow())

    def _write_file(self, spec: TableSchema, rel: Path, arrow: pa.Table) -> None:
        folder = self.staging / rel
        folder.mkdir(parents=True, exist_ok=True)
        n = len(list(folder.glob("part-*.parquet")))
        file_cols = [c.name for c in spec.file_columns]
        pq.write_table(arrow.select(file_cols).cast(spec.arrow_schema(with_partitions=False)),
                       folder / f"part-{n}.parquet", row_group_size=1 << 20)
        self._written.add(rel)
        self.rows[spec.name] = self.rows.get(spec.name, 0) + arrow.num_rows

    def commit(self) -> None:
        """Swap every replaced or written partition into place under the lake's lock."""
        targets = sorted(self._replace | self._written)
        with self.lake.lock(wait=self.wait):
            trash = self.lake.root / TRASH / self.id
            moves = self._staged_tops()
            journal = {"id": self.id, "remove": [str(p) for p in targets], "move_in": [str(p) for p in moves]}
            (self.staging / "_journal.json").write_text(json.dumps(journal))
            for rel in targets:
                live = self.lake.root / rel
                if live.exists():
                    (trash / rel).parent.mkdir(parents=True, exist_ok=True)
                    os.replace(live, trash / rel)
            for rel in moves:
                live = self.lake.root / rel
                live.parent.mkdir(parents=True, exist_ok=True)
                os.replace(self.staging / rel, live)
            shutil.rmtree(trash, ignore_errors=True)
            with contextlib.suppress(OSError):
                (self.lake.root / TRASH).rmdir()

    def _staged_tops(self) -> list[Path]:
        """The staged folders to move in: a replaced prefix as a whole, else each written partition."""
        tops: set[Path] = set()
        for w in self._written:
            covering = [r for r in self._replace if r == w or r in w.parents]
            tops.add(min(covering, key=lambda p: len(p.parts)) if covering else w)
        return sorted(t for t in tops if (self.staging / t).exists())


def tables_with_dataset() -> list[str]:
    """Every declared table partitioned first by dataset (all of them are, today)."""
    return [t.name for t in all_schemas().values() if t.partition_by[:1] == ("dataset",)]
