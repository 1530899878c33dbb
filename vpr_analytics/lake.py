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
leftovers (marked as such by its staging folder, which outlives its moves) are ignored by
readers and removed by `repair()`. Nothing here deletes a file unless a valid manifest
calls it retired or it belongs to a transaction that never committed (manifest.py checks
every entry; lake_recover.py rebuilds a lost manifest).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import stat
import sys
import time
import uuid
from collections.abc import Iterable, Iterator
from pathlib import Path

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from .errors import VprError
from .faults import checkpoint
from .manifest import MANIFEST, Manifest, ManifestError, fsync_dir, history_versions, link_problem
from .schema import TableSchema, all_schemas, schema
from .verify import file_sha256
from .views import write_duckdb_file

__all__ = ["MANIFEST", "Manifest", "ManifestError", "Lake", "Transaction", "partition_path", "file_sha256"]

STAGING = ".staging"
LOCK = ".lock"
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


def _under(file: str, prefix: Path) -> bool:
    return Path(file).parent == prefix or prefix in Path(file).parents


def transaction_of(name: str) -> str | None:
    """The id of the transaction that wrote data file `name` (`part-<txn>-<n>.parquet`)."""
    if not (name.startswith("part-") and name.endswith(".parquet")):
        return None
    txn, _, n = name[len("part-"):-len(".parquet")].rpartition("-")
    return txn if txn and n.isdigit() else None


class Lake:
    def __init__(self, root: Path | str | None = None):
        self.root = Path(root) if root is not None else default_root()

    def exists(self) -> bool:
        return self.root.is_dir()

    def manifest(self) -> Manifest:
        """The committed manifest, every entry checked (ManifestError if damaged).

        A lake without a manifest is empty, unless data files that no running or dead
        writer is staging are on disk: then the manifest was lost, and nothing may trust
        or extend the empty one (ManifestError; `vpr lake recover` rebuilds it)."""
        manifest = Manifest.read(self.root)
        if manifest is not None:
            return manifest
        orphans = self.unlisted(Manifest())[1]
        if orphans:
            raise ManifestError(f"{self.root / MANIFEST}: missing, but the lake holds {len(orphans)} data file(s); "
                                "run `vpr lake check`, then `vpr lake recover`")
        return Manifest()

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

    def data_files(self) -> list[str]:
        """Every regular `.parquet` file in the declared tables' folders (relative paths;
        symlinks, and what is not a regular file, are neither entered nor listed)."""
        out = []
        for table in all_schemas():
            folder = self.root / table
            if not folder.is_dir() or folder.is_symlink():
                continue
            for dirpath, _, names in os.walk(folder):
                rel_dir = os.path.relpath(dirpath, self.root)
                out += [f"{rel_dir}/{n}" for n in names
                        if n.endswith(".parquet") and stat.S_ISREG(os.lstat(os.path.join(dirpath, n)).st_mode)]
        return sorted(out)

    def unlisted(self, manifest: Manifest) -> tuple[list[str], list[str]]:
        """Data files `manifest` does not list, split into (staged, orphans).

        Staged files belong to a transaction whose staging folder still exists: a writer
        still running, or killed before its commit. They never held committed data. An
        orphan may have: the manifest lost track of it (`vpr lake check` calls that damage,
        `vpr lake recover` restores it); nothing deletes an orphan."""
        known = set(manifest.files) | set(manifest.retired)
        staging = self.root / STAGING
        staged: list[str] = []
        orphans: list[str] = []
        for rel in self.data_files():
            if rel in known:
                continue
            txn = transaction_of(Path(rel).name)
            (staged if txn and (staging / txn).is_dir() else orphans).append(rel)
        return staged, orphans

    def leftovers(self) -> list[Path]:
        """What dead (or running) writers left that no commit refers to: staging folders,
        half-written manifests and the files of uncommitted transactions."""
        manifest = self.manifest()
        out = [p for p in (self.root / STAGING).iterdir()] if (self.root / STAGING).is_dir() else []
        out += [p for p in self.root.glob(f".{MANIFEST}.*")]
        out += [self.root / rel for rel in self.unlisted(manifest)[0]]
        return sorted(out)

    def collect_garbage(self, *, grace: float = RETIRED_GRACE_SECONDS) -> list[str]:
        """Delete retired files older than `grace` seconds (call with the lock held)."""
        manifest = self.manifest()
        now = time.time()
        gone = [f for f, t in manifest.retired.items() if now - t >= grace]
        if not gone:
            return []
        for f in gone:
            checkpoint("lake.collect")
            _remove_inside(self.root, f)
            del manifest.retired[f]
        manifest.version = next_version(self.root, manifest)
        manifest.write(self.root)
        return gone

    def repair(self) -> list[Path]:
        """Remove every leftover of dead writers and every retired file; return what went.

        Needs a valid manifest (ManifestError otherwise): only files it calls retired, and
        files of transactions that never committed, are removed; orphans stay."""
        with self.lock():
            manifest = self.manifest()
            staged = [self.root / rel for rel in self.unlisted(manifest)[0]]
            # the staged files first: their staging folder is what marks them as never committed
            for p in staged:
                checkpoint("repair.remove")
                _remove_inside(self.root, str(p.relative_to(self.root)))
            rest = [p for p in (self.root / STAGING).iterdir()] if (self.root / STAGING).is_dir() else []
            rest += [p for p in self.root.glob(f".{MANIFEST}.*")]
            for p in rest:
                checkpoint("repair.remove")
                if p.is_dir() and not p.is_symlink():
                    shutil.rmtree(p, ignore_errors=True)
                else:
                    p.unlink(missing_ok=True)
            with contextlib.suppress(OSError):
                (self.root / STAGING).rmdir()
            removed = staged + sorted(rest)
            removed += [self.root / f for f in self.collect_garbage(grace=0.0)]
        return removed


def next_version(root: Path, manifest: Manifest) -> int:
    """The version of the next commit: above the current one and every kept copy."""
    return max([manifest.version, *history_versions(root)]) + 1


def _remove_inside(root: Path, rel: str) -> None:
    """Delete the lake file `root/rel` and its emptied folders, never anything outside the lake."""
    if link_problem(root, rel) is not None:
        return  # a manifest naming such a path is refused when read; this guards the moment of deletion
    path = root / rel
    path.unlink(missing_ok=True)
    real_root = os.path.realpath(root)
    parent = path.parent
    while parent != root and root in parent.parents and os.path.realpath(parent).startswith(real_root + "/"):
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
            self.lake.manifest()  # a damaged or lost manifest is refused before anything is staged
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
        self._staged[str(rel / name)] = {"rows": rows, "bytes": (folder / name).stat().st_size,
                                         "sha256": file_sha256(folder / name)}
        self.rows[spec.name] = self.rows.get(spec.name, 0) + rows

    def commit(self) -> None:
        """Move the staged files into place, then switch the manifest (the commit point)."""
        root = self.lake.root
        old = self.lake.manifest()
        version = next_version(root, old)
        written_parts = {Path(f).parent for f in self._staged}
        dropped = [f for f in old.files if any(_under(f, p) for p in self._replace | written_parts)]
        moved: list[str] = []
        try:
            for rel in self._staged:
                checkpoint("lake.move")
                (root / rel).parent.mkdir(parents=True, exist_ok=True)
                os.replace(self.staging / rel, root / rel)
                moved.append(rel)
            fsync_dir(root)
            self._switch_manifest(old, version, dropped)
        except BaseException as exc:
            if _committed_version(root) != version:
                for rel in moved:  # not committed: take our files back out of the table folders
                    _remove_inside(root, rel)
            if isinstance(exc, OSError):
                raise VprError(f"cannot commit to lake {root}: {exc.strerror or exc}") from None
            raise
        self.lake.collect_garbage()

    def _switch_manifest(self, old: Manifest, version: int, dropped: list[str]) -> None:
        root = self.lake.root
        now = time.time()
        new = Manifest(
            version=version,
            files={**{f: v for f, v in old.files.items() if f not in dropped}, **self._staged},
            retired={**old.retired, **dict.fromkeys(dropped, now)},
            committed_at=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(now)),
        )
        checkpoint("lake.before_manifest")
        new.write(root)
        checkpoint("lake.after_manifest")
        write_duckdb_file(root, new)


def _committed_version(root: Path) -> int | None:
    """The version `_manifest.json` holds now (None if it is absent or unreadable)."""
    try:
        manifest = Manifest.read(root)
    except ManifestError:
        return None
    return manifest.version if manifest is not None else None


def tables_with_dataset() -> list[str]:
    """Every declared table partitioned first by dataset (all of them are, today)."""
    return [t.name for t in all_schemas().values() if t.partition_by[:1] == ("dataset",)]
