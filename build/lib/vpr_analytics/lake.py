"""The lake: Hive-partitioned Parquet tables under one folder, with snapshot reads.

Layout: `<root>/<table>/<col>=<value>/.../part-<txn>-<n>.parquet`, partition columns in
the path only. Which files make up the lake is recorded in `<root>/_manifest.json`
(files, row counts, content hashes). A `Transaction` holds the lake's lock, builds every
new file in `<root>/.staging/<txn>/`, checks each table against data_schema/, moves the
files into their partition folders under fresh names and then replaces the manifest with
one `os.replace`: that is the commit point. Readers take the manifest they find when they
open the lake, so they see the old lake or the new one, never a mix; files dropped from the
manifest are deleted only after a grace period, so a reader that opened the old manifest
can finish. A writer killed at any point leaves the previous manifest in force; its
leftovers are ignored by readers and removed by `repair()`.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
import sys
import time
import uuid
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from .errors import VprError
from .faults import checkpoint
from .schema import TableSchema, all_schemas, schema
from .views import write_duckdb_file

STAGING = ".staging"
LOCK = ".lock"
MANIFEST = "_manifest.json"
DEFAULT_LAKE = "lake"
RETIRED_GRACE_SECONDS = 300.0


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
        if not value or "/" in value or "\\" in value or value in (".", "..") or "=" in value or "\0" in value:
            raise VprError(f"{col} {value!r} cannot be a partition name")
        parts.append(f"{col}={value}")
    if len(parts) != len(values):
        raise VprError(f"table {table.name}: partition values must be a prefix of {table.partition_by}")
    return Path(table.name, *parts)


@dataclass
class Manifest:
    """The committed state of the lake: every live file with its row count and hash."""

    version: int = 0
    files: dict[str, dict] = field(default_factory=dict)
    retired: dict[str, float] = field(default_factory=dict)
    committed_at: str = ""

    @classmethod
    def read(cls, root: Path) -> Manifest:
        path = root / MANIFEST
        try:
            raw = json.loads(path.read_text())
        except FileNotFoundError:
            return cls()
        except (OSError, ValueError) as exc:
            raise VprError(f"{path}: the lake's manifest is unreadable ({exc}); run `vpr lake check`") from None
        return cls(raw.get("version", 0), raw.get("files", {}), raw.get("retired", {}), raw.get("committed_at", ""))

    def write(self, root: Path) -> None:
        tmp = root / f".{MANIFEST}.{os.getpid()}.{uuid.uuid4().hex[:6]}"
        body = {"format": 1, "version": self.version, "committed_at": self.committed_at,
                "files": self.files, "retired": self.retired}
        try:
            with open(tmp, "w") as fh:
                json.dump(body, fh, indent=1, sort_keys=True)
                fh.flush()
                os.fsync(fh.fileno())
            checkpoint("manifest.replace")
            os.replace(tmp, root / MANIFEST)  # the commit point
        finally:
            tmp.unlink(missing_ok=True)
        _fsync_dir(root)

    def table_files(self, table: str) -> list[str]:
        prefix = table + "/"
        return sorted(f for f in self.files if f.startswith(prefix))


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _under(file: str, prefix: Path) -> bool:
    return Path(file).parent == prefix or prefix in Path(file).parents


class Lake:
    def __init__(self, root: Path | str | None = None):
        self.root = Path(root) if root is not None else default_root()

    def exists(self) -> bool:
        return self.root.is_dir()

    def manifest(self) -> Manifest:
        return Manifest.read(self.root)

    def has_partition(self, table: str, **values: str) -> bool:
        prefix = partition_path(schema(table), values)
        return any(_under(f, prefix) for f in self.manifest().table_files(table))

    def partition_values(self, table: str, column: str, **within: str) -> list[str]:
        """Values of partition column `column` in the committed lake (e.g. datasets of `scores`)."""
        spec = schema(table)
        prefix = partition_path(spec, within)
        depth = len(prefix.parts)
        values = set()
        for f in self.manifest().table_files(table):
            parts = Path(f).parts
            if Path(*parts[:depth]) == prefix and len(parts) > depth + 1 and parts[depth].startswith(f"{column}="):
                values.add(parts[depth][len(column) + 1:])
        return sorted(values)

    @contextlib.contextmanager
    def lock(self, *, wait: bool = True) -> Iterator[None]:
        """Exclusive lock serialising writers of this lake."""
        self.root.mkdir(parents=True, exist_ok=True)
        with open(self.root / LOCK, "a+") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                if not wait:
                    raise VprError(f"lake {self.root} is locked by another writer (run again without --no-wait to wait)") from None
                print(f"waiting for another writer to finish with lake {self.root} ...", file=sys.stderr)
                fcntl.flock(fh, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(fh, fcntl.LOCK_UN)

    def transaction(self, *, wait: bool = True) -> Transaction:
        return Transaction(self, wait=wait)

    def leftovers(self) -> list[Path]:
        """Files and folders no committed manifest refers to: dead writers' staging and files."""
        live = set(self.manifest().files) | set(self.manifest().retired)
        out = [p for p in (self.root / STAGING).iterdir()] if (self.root / STAGING).is_dir() else []
        out += [p for p in self.root.glob(f".{MANIFEST}.*")]
        for table in all_schemas():
            folder = self.root / table
            if folder.is_dir():
                out += [p for p in folder.rglob("*.parquet") if str(p.relative_to(self.root)) not in live]
        return sorted(out)

    def collect_garbage(self, *, grace: float = RETIRED_GRACE_SECONDS) -> list[str]:
        """Delete retired files older than `grace` seconds (call with the lock held)."""
        manifest = self.manifest()
        now = time.time()
        gone = [f for f, t in manifest.retired.items() if now - t >= grace]
        if not gone:
            return []
        for f in gone:
            (self.root / f).unlink(missing_ok=True)
            _remove_empty_parents(self.root / f, self.root)
            del manifest.retired[f]
        manifest.write(self.root)
        return gone

    def repair(self) -> list[Path]:
        """Remove every leftover of dead writers and every retired file; return what went."""
        with self.lock():
            removed = self.leftovers()
            for p in removed:
                if p.is_dir():
                    shutil.rmtree(p, ignore_errors=True)
                else:
                    p.unlink(missing_ok=True)
                    _remove_empty_parents(p, self.root)
            removed += [self.root / f for f in self.collect_garbage(grace=0.0)]
        return removed


def _remove_empty_parents(path: Path, root: Path) -> None:
    parent = path.parent
    while parent != root and root in parent.parents:
        try:
            parent.rmdir()
        except OSError:
            return
        parent = parent.parent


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
        self._staged: dict[str, dict] = {}  # relative file path -> rows, sha256
        self.rows: dict[str, int] = {}
        self._lock: contextlib.AbstractContextManager[None] | None = None

    def __enter__(self) -> Transaction:
        self._lock = self.lake.lock(wait=self.wait)
        self._lock.__enter__()
        try:
            self.staging.mkdir(parents=True, exist_ok=False)
        except BaseException:
            self._lock.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        try:
            if exc_type is None:
                self.commit()
        finally:
            shutil.rmtree(self.staging, ignore_errors=True)
            with contextlib.suppress(OSError):
                (self.lake.root / STAGING).rmdir()
            assert self._lock is not None
            self._lock.__exit__(None, None, None)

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
            self.write_batches(table, [arrow], partition=partition, origin=origin)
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

    def write_batches(self, table: str, batches: Iterable[pa.Table], *, partition: dict[str, str],
                      origin: str = "") -> None:
        """Stage one partition file from `batches` (each checked like `write`), a row group at a time.

        Keeps memory to one batch for tables too large to build whole (full score matrices).
        """
        spec = schema(table)
        if set(partition) != set(spec.partition_by):
            raise VprError(f"table {spec.name}: partition must give {list(spec.partition_by)}")
        self._stage(spec, partition_path(spec, partition),
                    (spec.conform(batch, origin=origin, constants=partition) for batch in batches))

    def _write_file(self, spec: TableSchema, rel: Path, arrow: pa.Table) -> None:
        file_cols = [c.name for c in spec.file_columns]
        self._stage(spec, rel, [arrow.select(file_cols).cast(spec.arrow_schema(with_partitions=False))])

    def _stage(self, spec: TableSchema, rel: Path, file_tables: Iterable[pa.Table]) -> None:
        """Write `file_tables` (checked, file columns only) as one staged Parquet file of partition `rel`."""
        folder = self.staging / rel
        folder.mkdir(parents=True, exist_ok=True)
        name = f"part-{self.id}-{len(self._staged)}.parquet"
        checkpoint("lake.write")
        rows = 0
        try:
            with pq.ParquetWriter(folder / name, spec.arrow_schema(with_partitions=False)) as writer:
                for part in file_tables:
                    writer.write_table(part, row_group_size=1 << 20)
                    rows += part.num_rows
        except OSError as exc:  # ENOSPC, EIO, quota: the transaction aborts, the lake stays as it was
            raise VprError(f"cannot write {folder / name}: {exc.strerror or exc}") from None
        self._staged[str(rel / name)] = {"rows": rows, "sha256": file_sha256(folder / name)}
        self.rows[spec.name] = self.rows.get(spec.name, 0) + rows

    def commit(self) -> None:
        """Move the staged files into place, then switch the manifest (the commit point)."""
        root = self.lake.root
        old = self.lake.manifest()
        written_parts = {Path(f).parent for f in self._staged}
        dropped = [f for f in old.files if any(_under(f, p) for p in self._replace | written_parts)]
        moved: list[str] = []
        try:
            for rel in self._staged:
                checkpoint("lake.move")
                (root / rel).parent.mkdir(parents=True, exist_ok=True)
                os.replace(self.staging / rel, root / rel)
                moved.append(rel)
            _fsync_dir(root)
            self._switch_manifest(old, dropped)
        except BaseException as exc:
            if not (root / MANIFEST).exists() or self.lake.manifest().version == old.version:
                for rel in moved:  # not committed: take our files back out of the table folders
                    (root / rel).unlink(missing_ok=True)
                    _remove_empty_parents(root / rel, root)
            if isinstance(exc, OSError):
                raise VprError(f"cannot commit to lake {root}: {exc.strerror or exc}") from None
            raise
        self.lake.collect_garbage()

    def _switch_manifest(self, old: Manifest, dropped: list[str]) -> None:
        root = self.lake.root
        now = time.time()
        new = Manifest(
            version=old.version + 1,
            files={**{f: v for f, v in old.files.items() if f not in dropped}, **self._staged},
            retired={**old.retired, **dict.fromkeys(dropped, now)},
            committed_at=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(now)),
        )
        checkpoint("lake.before_manifest")
        new.write(root)
        checkpoint("lake.after_manifest")
        write_duckdb_file(root, new)


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def tables_with_dataset() -> list[str]:
    """Every declared table partitioned first by dataset (all of them are, today)."""
    return [t.name for t in all_schemas().values() if t.partition_by[:1] == ("dataset",)]
