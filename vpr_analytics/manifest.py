"""The lake's manifest: which files make up the committed lake, checked before anything trusts it.

`<root>/_manifest.json` lists every live file (relative path -> rows, bytes, sha256) and
every retired one (relative path -> when it was dropped). Replacing it with one
`os.replace` is a transaction's commit point. After each commit a copy is kept as
`_manifest.<version>.json` (the last HISTORY_KEEP of them), so `vpr lake recover` can
return to the last committed state when `_manifest.json` itself is damaged.

Nothing outside the lake may be read or deleted because of a manifest, so every entry is
checked when a manifest is read: a relative, normalised path of a `.parquet` file inside a
table folder, through no symlink leading out of the lake. Any problem (invalid JSON, a
wrong shape, a bad entry) raises ManifestError, one line `<manifest>: <problem>`.
This module sits below lake.py and views.py (it imports neither).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import posixpath
import re
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import VprError
from .faults import checkpoint

MANIFEST = "_manifest.json"
HISTORY_KEEP = 5
HISTORY_RE = re.compile(r"^_manifest\.(\d+)\.json$")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")
_TOP_KEYS = {"format", "version", "committed_at", "files", "retired"}


class ManifestError(VprError):
    """The manifest is missing, unreadable, of the wrong shape, or names a path it must not."""


def history_path(root: Path, version: int) -> Path:
    return root / f"_manifest.{version}.json"


def history_versions(root: Path) -> list[int]:
    """Versions of the committed manifests kept beside `_manifest.json`, newest first."""
    try:
        names = os.listdir(root)
    except OSError:
        return []
    return sorted((int(m.group(1)) for n in names if (m := HISTORY_RE.match(n))), reverse=True)


def entry_problem(rel: object) -> str | None:
    """Why `rel` cannot name a file of the lake (None when it can): lexical checks only."""
    if not isinstance(rel, str) or not rel:
        return "is not a non-empty string"
    if "\0" in rel or "\\" in rel:
        return "contains a NUL or a backslash"
    if rel.startswith("/"):
        return "is an absolute path"
    if posixpath.normpath(rel) != rel or any(p in ("", ".", "..") for p in rel.split("/")):
        return "is not a normalised relative path inside the lake"
    parts = rel.split("/")
    if len(parts) < 2 or not rel.endswith(".parquet"):
        return "is not a .parquet file inside a table folder"
    if parts[0].startswith((".", "_")):
        return "is not inside a table folder"
    return None


def _is_inside(path: str, real_root: str) -> bool:
    return path == real_root or path.startswith(real_root.rstrip("/") + "/")


def link_problem(root: Path, rel: str, *, _dirs: dict[str, bool] | None = None) -> str | None:
    """Why `root/rel` leads out of the lake through a symlink (None when it does not)."""
    real_root = os.path.realpath(root)
    folder = posixpath.dirname(rel)
    cache = _dirs if _dirs is not None else {}
    if folder not in cache:
        cache[folder] = _is_inside(os.path.realpath(os.path.join(root, folder)), real_root)
    if not cache[folder]:
        return f"passes through a symlink leading out of the lake ({folder} -> {os.path.realpath(os.path.join(root, folder))})"
    path = os.path.join(root, rel)
    if os.path.islink(path) and not _is_inside(os.path.realpath(path), real_root):
        return f"is a symlink leading out of the lake (-> {os.path.realpath(path)})"
    return None


def _int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def shape_problems(raw: Any) -> list[tuple[str, str]]:
    """Every problem of a parsed manifest's shape, as (where, problem): '' is the manifest itself."""
    if not isinstance(raw, dict):
        return [("", f"is not a JSON object (got {type(raw).__name__})")]
    out: list[tuple[str, str]] = []
    unknown = sorted(set(raw) - _TOP_KEYS)
    if unknown:
        out.append(("", f"has unknown keys {unknown}"))
    if raw.get("format", 1) != 1:
        out.append(("", f"has format {raw.get('format')!r}; this version reads format 1"))
    for key, kind in (("version", "a non-negative integer"), ("files", "an object"), ("retired", "an object")):
        if key not in raw:
            out.append(("", f"has no {key!r} key"))
        elif not (_int(raw[key]) if key == "version" else isinstance(raw[key], dict)):
            out.append(("", f"{key!r} is not {kind} (got {type(raw[key]).__name__})"))
    if not isinstance(raw.get("committed_at", ""), str):
        out.append(("", "'committed_at' is not a string"))
    files: dict = raw["files"] if isinstance(raw.get("files"), dict) else {}
    retired: dict = raw["retired"] if isinstance(raw.get("retired"), dict) else {}
    for rel, meta in files.items():
        problem = entry_problem(rel)
        if problem is None and not isinstance(meta, dict):
            problem = f"has {type(meta).__name__} for its metadata, not an object"
        elif problem is None and not _int(meta.get("rows")):
            problem = "has no non-negative integer 'rows'"
        elif problem is None and not (isinstance(meta.get("sha256"), str) and _SHA256.match(meta["sha256"])):
            problem = "has no 'sha256' of 64 hex digits"
        elif problem is None and "bytes" in meta and not _int(meta["bytes"]):
            problem = "has a 'bytes' that is not a non-negative integer"
        elif problem is None and rel in retired:
            problem = "is both live and retired"
        if problem:
            out.append((f"files entry {rel!r}", problem))
    for rel, when in retired.items():
        problem = entry_problem(rel)
        if problem is None and not (isinstance(when, int | float) and not isinstance(when, bool) and math.isfinite(when)):
            problem = "has a retirement time that is not a number"
        if problem:
            out.append((f"retired entry {rel!r}", problem))
    return out


@dataclass
class Manifest:
    """The committed state of the lake: every live file with its row count and hash."""

    version: int = 0
    files: dict[str, dict] = field(default_factory=dict)
    retired: dict[str, float] = field(default_factory=dict)
    committed_at: str = ""

    @classmethod
    def parse(cls, text: str | bytes, where: str) -> Manifest:
        """The manifest in `text` (from `where`, named in errors), after every shape check."""
        manifest, problems = _parse(text)
        if problems:
            raise ManifestError(_message(where, problems))
        assert manifest is not None
        return manifest

    @classmethod
    def load(cls, path: Path, root: Path) -> Manifest | None:
        """The manifest stored at `path` (None when there is none), every check passed."""
        manifest, problems = diagnose(path, root)
        if problems:
            raise ManifestError(_message(str(path), problems))
        return manifest

    @classmethod
    def read(cls, root: Path) -> Manifest | None:
        """The committed manifest of the lake at `root`, or None when it has none."""
        return cls.load(root / MANIFEST, root)

    def link_problems(self, root: Path) -> list[tuple[str, str]]:
        """Entries that lead out of the lake through a symlink, as (where, problem)."""
        dirs: dict[str, bool] = {}
        out = []
        for kind, entries in (("files", self.files), ("retired", self.retired)):
            for rel in entries:
                problem = link_problem(root, rel, _dirs=dirs)
                if problem:
                    out.append((f"{kind} entry {rel!r}", problem))
        return out

    def body(self) -> dict:
        return {"format": 1, "version": self.version, "committed_at": self.committed_at,
                "files": self.files, "retired": self.retired}

    def write(self, root: Path) -> None:
        """Replace `<root>/_manifest.json` atomically (the commit point), then keep a copy of it."""
        _write_json(root, root / MANIFEST, self.body(), point="manifest.replace")
        checkpoint("manifest.history")
        with contextlib.suppress(OSError):  # the copy helps recovery; failing to write it fails no commit
            _write_json(root, history_path(root, self.version), self.body(), point="manifest.history_replace")
            for old in history_versions(root)[HISTORY_KEEP:]:
                history_path(root, old).unlink(missing_ok=True)

    def table_files(self, table: str) -> list[str]:
        prefix = table + "/"
        return sorted(f for f in self.files if f.startswith(prefix))


def _message(where: str, problems: list[tuple[str, str]]) -> str:
    entry, problem = problems[0]
    more = f" (and {len(problems) - 1} more problem(s))" if len(problems) > 1 else ""
    return f"{where}: {entry + ' ' if entry else ''}{problem}{more}; run `vpr lake check`, then `vpr lake recover`"


def _parse(text: str | bytes) -> tuple[Manifest | None, list[tuple[str, str]]]:
    try:
        raw = json.loads(text)
    except (ValueError, RecursionError) as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return None, [("", f"is not valid JSON ({first})")]
    problems = shape_problems(raw)
    if problems:
        return None, problems
    return Manifest(raw["version"], raw["files"], raw["retired"], raw.get("committed_at", "")), []


def diagnose(path: Path, root: Path) -> tuple[Manifest | None, list[tuple[str, str]]]:
    """The manifest at `path` and every problem found in it, as (where, problem): its JSON,
    its shape, its entries, symlinks, and (for `_manifest.json`) whether it still equals the
    copy kept when its version was committed. The manifest is None when absent or damaged."""
    try:
        text = path.read_bytes()
    except FileNotFoundError:
        return None, []
    except OSError as exc:
        return None, [("", f"cannot be read ({exc.strerror or exc})")]
    manifest, problems = _parse(text)
    if manifest is None:
        return None, problems
    problems = manifest.link_problems(root)
    if not problems and path.name == MANIFEST:
        copy = history_path(root, manifest.version)
        with contextlib.suppress(OSError):
            if copy.read_bytes() != text:
                problems = [("", f"differs from {copy.name}, the copy kept when version "
                                 f"{manifest.version} was committed")]
    return (None, problems) if problems else (manifest, [])


def _write_json(root: Path, dest: Path, body: dict, *, point: str) -> None:
    tmp = root / f".{MANIFEST}.{os.getpid()}.{uuid.uuid4().hex[:6]}"
    try:
        with open(tmp, "w") as fh:
            json.dump(body, fh, indent=1, sort_keys=True)
            fh.flush()
            os.fsync(fh.fileno())
        checkpoint(point)
        os.replace(tmp, dest)
    finally:
        tmp.unlink(missing_ok=True)
    fsync_dir(root)


def fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
