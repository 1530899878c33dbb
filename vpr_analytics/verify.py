"""Readers verify what they read: a lake file's content is checked against the hash the
manifest recorded at commit before any query of this process reads it.

Each file is hashed once per process; the result is kept with the file's size, mtime and
inode, so a file changed afterwards is hashed again. The engine verifies the files of each
lake table a query names before it runs (a table named nowhere in the text cannot be read
through its view); `vpr sql` texts that call a file-reading table function (read_parquet,
glob, ...) have every file of the lake verified.
"""

from __future__ import annotations

import hashlib
import os
import stat
from pathlib import Path

from .errors import VprError
from .manifest import Manifest

_VERIFIED: dict[str, tuple[int, int, int, str]] = {}  # path -> (size, mtime_ns, inode, sha256) found good


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def verify_file(root: Path, rel: str, meta: dict) -> None:
    """Raise VprError unless `root/rel` holds the content `meta` (a manifest entry) records."""
    path = root / rel
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise VprError(f"{path}: is missing; run `vpr lake check`") from None
    except OSError as exc:
        raise VprError(f"{path}: cannot be read ({exc.strerror or exc}); run `vpr lake check`") from None
    if not stat.S_ISREG(st.st_mode):
        raise VprError(f"{path}: is not a regular file; run `vpr lake check`")
    key = (st.st_size, st.st_mtime_ns, st.st_ino, str(meta["sha256"]))
    if _VERIFIED.get(str(path)) == key:
        return
    try:
        good = meta.get("bytes", st.st_size) == st.st_size and file_sha256(path) == meta["sha256"]
    except OSError as exc:
        raise VprError(f"{path}: cannot be read ({exc.strerror or exc}); run `vpr lake check`") from None
    if not good:
        raise VprError(f"{path}: content does not match the manifest; run `vpr lake check`")
    _VERIFIED[str(path)] = key


class Verifier:
    """Verifies the files of one manifest (a reader's snapshot), table by table, once each."""

    def __init__(self, root: Path, manifest: Manifest, tables: list[str]):
        self.root = root
        self.manifest = manifest
        self.pending = set(tables)  # lake tables whose files are not verified yet

    def tables(self, names: set[str] | list[str]) -> None:
        for table in sorted(self.pending & set(names)):
            for rel in self.manifest.table_files(table):
                verify_file(self.root, rel, self.manifest.files[rel])
            self.pending.discard(table)

    def named_in(self, text: str) -> None:
        """Verify every table whose name occurs in `text` (a query can read a view only by
        naming it, so this over-approximates what it reads)."""
        if self.pending:
            lowered = text.lower()
            self.tables({t for t in self.pending if t in lowered})

    def everything(self) -> None:
        self.tables(set(self.pending))
