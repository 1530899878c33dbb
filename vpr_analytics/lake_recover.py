"""`vpr lake recover`: rebuild a lost or damaged manifest from the kept copies and the disk.

1. The base: the newest committed manifest that is valid and whose files are all on disk,
   tried in this order: `_manifest.json` (if it still equals the copy kept at its commit),
   then the copies `_manifest.<version>.json`, newest first. When one is found the lake
   returns exactly to that committed state; when none is whole, the newest valid one less
   the files gone from disk (reported as missing).
2. Every data file on disk that the base neither lists nor retires, and that no running or
   dead writer is staging (an orphan), is restored when it can be: its path is a partition
   of a declared table, its schema matches data_schema/, its partition holds no committed
   file, and no kept manifest recorded a different content for it. Row counts and hashes
   are taken from the file. Among orphans of one partition written by different
   transactions, the newest transaction's files win.
3. The others are moved (never deleted) to `_quarantine/<time>/` inside the lake, each
   with the reason, and the damaged `_manifest.json` is kept as `_manifest.damaged-<time>.json`.
4. The new manifest is committed like any other (next version, kept copy, lake.duckdb).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from .errors import VprError
from .faults import checkpoint
from .lake import Lake, file_sha256, partition_path, transaction_of
from .manifest import MANIFEST, Manifest, diagnose, history_path, history_versions
from .schema import TableSchema, all_schemas
from .views import write_duckdb_file

QUARANTINE = "_quarantine"


@dataclass
class RecoverReport:
    base: str  # where the committed state came from
    version: int | None = None  # the version written (None: nothing needed doing)
    kept: int = 0  # files of the base manifest
    restored: list[str] = field(default_factory=list)
    quarantined: list[tuple[str, str]] = field(default_factory=list)  # (file, why); moved to `quarantine`
    damaged: list[str] = field(default_factory=list)  # files the base lists whose content differs
    missing: list[str] = field(default_factory=list)  # files the base listed that are gone from disk
    backup: Path | None = None
    quarantine: Path | None = None


def _candidates(root: Path) -> tuple[list[tuple[str, Manifest]], int]:
    """Valid committed manifests, newest first, and the highest version seen."""
    out: list[tuple[str, Manifest]] = []
    highest = 0
    current, _ = diagnose(root / MANIFEST, root)
    if current is not None:
        out.append((MANIFEST, current))
        highest = current.version
    for version in history_versions(root):
        highest = max(highest, version)
        copy, _ = diagnose(history_path(root, version), root)
        if copy is not None and (current is None or copy.version != current.version):
            out.append((history_path(root, version).name, copy))
    out.sort(key=lambda c: -c[1].version)
    return out, highest


def _file_schema_ok(spec: TableSchema, got: pa.Schema) -> bool:
    """The file's columns are the table's file columns (a nullable one may be absent: it was
    declared after the file was written), with the declared types."""
    want = {f.name: f.type for f in spec.arrow_schema(with_partitions=False)}
    if any(name not in want or want[name] != got.field(name).type for name in got.names):
        return False
    return all(name in got.names or spec.column(name).nullable for name in want)


def _restorable(root: Path, rel: str) -> tuple[dict | None, str]:
    """(manifest entry, "") for an orphan that can be restored, else (None, why not)."""
    parts = rel.split("/")
    spec = all_schemas().get(parts[0])
    if spec is None:
        return None, "belongs to no declared table"
    values = {}
    for part in parts[1:-1]:
        col, eq, value = part.partition("=")
        if not eq:
            return None, f"folder {part!r} is not a partition"
        values[col] = value
    try:
        if list(values) != list(spec.partition_by) or str(partition_path(spec, values)) != "/".join(parts[:-1]):
            return None, f"is not in a partition folder of table {spec.name} ({', '.join(spec.partition_by)})"
    except VprError as exc:
        return None, str(exc)
    path = root / rel
    if path.is_symlink():
        return None, "is a symlink"
    try:
        pf = pq.ParquetFile(path)
        got, rows = pf.schema_arrow, pf.metadata.num_rows
    except (pa.ArrowException, OSError) as exc:
        return None, f"is not a readable Parquet file ({str(exc).splitlines()[0]})"
    if not _file_schema_ok(spec, got):
        return None, f"schema {got.names} does not match data_schema/{spec.name}.toml"
    return {"rows": rows, "bytes": path.stat().st_size, "sha256": file_sha256(path)}, ""


def _order_key(root: Path, rel: str) -> tuple[str, int, str]:
    """Newer transactions sort later: by the time stamp (to the second) that starts a
    transaction id (it survives copies that reset file times), then by the file's time."""
    txn = transaction_of(Path(rel).name) or ""
    return (txn.split("-", 1)[0], (root / rel).stat().st_mtime_ns, txn)


def recover(lake: Lake) -> RecoverReport:
    """Rebuild the manifest of `lake` (see the module docstring); returns what was done."""
    root = lake.root
    if not lake.exists():
        raise VprError(f"no lake at {root}")
    with lake.lock():
        candidates, highest = _candidates(root)
        base_name, base, missing = "no committed manifest (the files on disk alone)", Manifest(), []
        complete = [(n, m) for n, m in candidates if all((root / rel).is_file() for rel in m.files)]
        if complete:
            base_name, base = complete[0]
        elif candidates:  # no kept state is whole: the newest, less the files gone from disk
            base_name, base = candidates[0]
            missing = sorted(rel for rel in base.files if not (root / rel).is_file())
            base = Manifest(base.version, {r: m for r, m in base.files.items() if r not in missing},
                            dict(base.retired), base.committed_at)
        report = RecoverReport(base=base_name, kept=len(base.files), missing=missing)
        report.damaged = [rel for rel, meta in sorted(base.files.items()) if file_sha256(root / rel) != meta["sha256"]]
        recorded = {rel: meta["sha256"] for _, m in candidates for rel, meta in m.files.items()}
        orphans = lake.unlisted(base)[1]
        base_parts = {str(Path(rel).parent) for rel in base.files}
        chosen: dict[str, list[tuple[str, dict]]] = {}
        for rel in sorted(orphans, key=lambda r: _order_key(root, r)):
            entry, why = _restorable(root, rel)
            if entry is not None and rel in recorded and recorded[rel] != entry["sha256"]:
                entry, why = None, "its content differs from what a committed manifest recorded for it"
            part = str(Path(rel).parent)
            if entry is not None and part in base_parts:
                entry, why = None, "its partition already holds a committed file"
            if entry is None:
                report.quarantined.append((rel, why))
                continue
            group = chosen.setdefault(part, [])
            if group and transaction_of(Path(group[0][0]).name) != transaction_of(Path(rel).name):
                report.quarantined += [(r, "a later transaction wrote the same partition") for r, _ in group]
                group.clear()
            group.append((rel, entry))
        restored = {rel: entry for group in chosen.values() for rel, entry in group}
        report.restored = sorted(restored)
        nothing_changes = not restored and not report.quarantined and not missing
        if nothing_changes and (base_name == MANIFEST or not candidates and not (root / MANIFEST).exists()):
            return report  # the manifest is intact, or the lake is empty: nothing to do
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        if (root / MANIFEST).exists():  # what it replaces is kept, damaged or not
            report.backup = root / f"_manifest.damaged-{stamp}.json"
            checkpoint("recover.backup")
            tmp = report.backup.with_name(f".{report.backup.name}.tmp")
            tmp.write_bytes((root / MANIFEST).read_bytes())
            os.replace(tmp, report.backup)
        if report.quarantined:
            report.quarantine = root / QUARANTINE / stamp
            for rel, _ in report.quarantined:
                checkpoint("recover.quarantine")
                dest = report.quarantine / rel
                dest.parent.mkdir(parents=True, exist_ok=True)
                os.replace(root / rel, dest)
            (report.quarantine / "REASONS.txt").write_text("".join(f"{rel}: {why}\n" for rel, why in report.quarantined))
        new = Manifest(
            version=max(highest, base.version) + 1,
            files={**base.files, **restored},
            retired={rel: t for rel, t in base.retired.items() if (root / rel).exists()},
            committed_at=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        )
        checkpoint("recover.before_manifest")
        new.write(root)
        checkpoint("recover.after_manifest")
        write_duckdb_file(root, new)
        report.version = new.version
    return report
