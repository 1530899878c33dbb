"""`vpr fetch`: download a registered dataset, resume, verify, unpack safely.

Downloads go to `DEST/.downloads/<file>.part`; an interrupted download resumes with an
HTTP Range request (a server that ignores it is read again from the start). When the
registry gives a sha256 the file must match it. Archives (zip, tar, tar.gz/bz2/xz) are
checked member by member before anything is written: absolute names, `..` components,
links pointing outside the destination and special files are refused. The dataset
folder found inside is moved to `DEST/<first registry folder>`.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import stat
import sys
import tarfile
import urllib.error
import urllib.parse
import urllib.request
import zipfile
from pathlib import Path, PurePosixPath

from ..errors import VprError
from .registry import DatasetEntry, Source

CHUNK = 1 << 16
TIMEOUT = 60


def download(url: str, target: Path, *, sha256: str | None = None, progress: bool = True) -> Path:
    """Download `url` to `target` (resuming `target.part`), verify `sha256` if given."""
    target.parent.mkdir(parents=True, exist_ok=True)
    part = target.with_name(target.name + ".part")
    if target.exists() and (sha256 is None or file_sha256(target) == sha256):
        return target
    have = part.stat().st_size if part.exists() else 0
    request = urllib.request.Request(url, headers={"User-Agent": "vpr-analytics", **({"Range": f"bytes={have}-"} if have else {})})
    try:
        response = urllib.request.urlopen(request, timeout=TIMEOUT)
    except urllib.error.HTTPError as exc:
        if exc.code == 416 and have:  # nothing left to send: the partial file is complete
            response = None
        else:
            raise VprError(f"download of {url} failed: HTTP {exc.code} {exc.reason}") from None
    except (urllib.error.URLError, OSError) as exc:
        raise VprError(f"download of {url} failed: {getattr(exc, 'reason', exc)}") from None
    if response is not None:
        with response:
            resumed = response.status == 206 and _range_start(response.headers.get("Content-Range")) == have
            if not resumed:
                have = 0
            length = response.headers.get("Content-Length")
            total = have + int(length) if length and length.isdigit() else None
            from tqdm import tqdm

            with open(part, "ab" if resumed else "wb") as fh, tqdm(
                total=total, initial=have, unit="B", unit_scale=True, unit_divisor=1024, desc=target.name,
                file=sys.stderr, leave=False, disable=not progress or not sys.stderr.isatty(),
            ) as bar:
                try:
                    while chunk := response.read(CHUNK):
                        fh.write(chunk)
                        bar.update(len(chunk))
                except (OSError, urllib.error.URLError) as exc:
                    raise VprError(f"download of {url} interrupted after {fh.tell()} bytes ({exc}); "
                                   "run the same command again to resume") from None
            if total is not None and part.stat().st_size < total:
                raise VprError(f"download of {url} ended early ({part.stat().st_size} of {total} bytes); "
                               "run the same command again to resume")
    if sha256 is not None:
        got = file_sha256(part)
        if got != sha256:
            part.unlink()
            raise VprError(f"{url}: checksum mismatch: sha256 {got}, the registry expects {sha256}; "
                           "the download was deleted")
    os.replace(part, target)
    return target


def _range_start(header: str | None) -> int | None:
    """The first byte of a `Content-Range: bytes START-END/TOTAL` header."""
    if not header or not header.startswith("bytes "):
        return None
    try:
        return int(header[6:].split("-", 1)[0])
    except ValueError:
        return None


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(1 << 20):
            h.update(chunk)
    return h.hexdigest()


def _check_name(archive: Path, name: str) -> PurePosixPath:
    p = PurePosixPath(name.replace("\\", "/"))
    if p.is_absolute() or name.startswith(("/", "\\")) or (p.parts and ":" in p.parts[0]) or ".." in p.parts:
        raise VprError(f"{archive}: refuses member {name!r}: it would be written outside the destination")
    return p


def _check_link(archive: Path, member: PurePosixPath, target: str) -> None:
    if target.startswith("/") or PurePosixPath(target).is_absolute():
        raise VprError(f"{archive}: refuses link {str(member)!r} -> {target!r}: it points outside the destination")
    depth = len(member.parts) - 1
    for part in PurePosixPath(target).parts:
        depth += -1 if part == ".." else (0 if part == "." else 1)
        if depth < 0:
            raise VprError(f"{archive}: refuses link {str(member)!r} -> {target!r}: it points outside the destination")


def safe_unpack(archive: Path, dest: Path) -> None:
    """Unpack a zip or tar archive into `dest` after checking every member (see module docstring).

    The sizes the members declare must fit in the free space of `dest` (a zip bomb or a
    header claiming terabytes is refused before anything is written); a corrupt archive
    is a VprError, whatever the decompressor raised.
    """
    dest.mkdir(parents=True, exist_ok=True)
    try:
        _unpack(archive, dest)
    except VprError:
        raise
    except OSError as exc:  # a full disk, or a decompressor's "invalid data stream"
        raise VprError(f"{archive}: cannot unpack ({exc.strerror or _first_line(exc)})") from None
    except Exception as exc:  # zipfile / tarfile / zlib / lzma on hostile bytes
        raise VprError(f"{archive}: corrupt archive ({type(exc).__name__}: {_first_line(exc)})") from None


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else type(exc).__name__


def _check_space(archive: Path, dest: Path, total: int) -> None:
    free = shutil.disk_usage(dest).free
    if total > free:
        raise VprError(f"{archive}: members declare {total} bytes in all but {dest} has only {free} bytes free")


def _unpack(archive: Path, dest: Path) -> None:
    if zipfile.is_zipfile(archive):
        with zipfile.ZipFile(archive) as zf:
            infos = zf.infolist()
            for info in infos:
                _check_name(archive, info.filename)
                if stat.S_ISLNK(info.external_attr >> 16):
                    raise VprError(f"{archive}: refuses member {info.filename!r}: symbolic links are not unpacked")
            _check_space(archive, dest, sum(info.file_size for info in infos))  # zipfile stops at file_size
            for info in infos:
                zf.extract(info, dest)
        return
    try:
        tf = tarfile.open(archive)
    except (tarfile.TarError, OSError) as exc:
        raise VprError(f"{archive}: neither a zip nor a tar archive ({_first_line(exc)})") from None
    with tf:
        members = tf.getmembers()
        for m in members:
            name = _check_name(archive, m.name)
            if m.issym() or m.islnk():
                _check_link(archive, name, m.linkname if m.issym() else "/".join([".."] * (len(name.parts) - 1) + [m.linkname]))
            elif not (m.isfile() or m.isdir()):
                raise VprError(f"{archive}: refuses member {m.name!r}: special files are not unpacked")
        _check_space(archive, dest, sum(m.size for m in members if m.isfile()))
        if hasattr(tarfile, "data_filter"):
            tf.extractall(dest, members=members, filter="data")
        else:  # pragma: no cover - Python without extraction filters
            tf.extractall(dest, members=members)


def find_dataset_root(entry: DatasetEntry, folder: Path, max_depth: int = 4) -> Path | None:
    """The folder under `folder` holding the entry's query and reference folders (a registry name preferred)."""
    found = []
    for current, dirs, _ in os.walk(folder):
        here = Path(current)
        if len(here.relative_to(folder).parts) > max_depth:
            dirs.clear()
            continue
        if (here / entry.queries).is_dir() and (here / entry.refs).is_dir():
            found.append(here)
    if not found:
        return None
    named = [p for p in found if p.name in entry.folders]
    return (named or found)[0]


def archive_name(source: Source) -> str:
    name = PurePosixPath(urllib.parse.urlparse(source.url).path).name
    return name if name and name not in ("download", "files-archive") else "download.archive"


def fetch(entry: DatasetEntry, dest: Path, *, source: int | None = None, progress: bool = True) -> Path:
    """Download, verify and unpack the dataset into `dest/<folder>`; the folder it ends in."""
    final = dest / entry.folders[0]
    if (final / entry.queries).is_dir() and (final / entry.refs).is_dir():
        return final
    archives = [s for s in entry.sources if s.kind == "archive"]
    if not archives:
        raise VprError(f"dataset {entry.name} has no downloadable source in the registry; "
                       f"{entry.fetch_hint(dest)}")
    if source is not None and not 0 <= source < len(archives):
        raise VprError(f"dataset {entry.name} has {len(archives)} downloadable source(s); --source must be 0..{len(archives) - 1}")
    chosen = [archives[source]] if source is not None else archives
    errors = []
    for src in chosen:
        target = dest / ".downloads" / f"{entry.name}-{archive_name(src)}"
        try:
            path = download(src.url, target, sha256=src.sha256, progress=progress)
        except VprError as exc:
            errors.append(str(exc))
            continue
        staging = dest / f".unpack-{entry.name}"
        shutil.rmtree(staging, ignore_errors=True)
        try:
            safe_unpack(path, staging)
            root = find_dataset_root(entry, staging)
            if root is None:
                raise VprError(f"{path}: unpacked, but no folder in it holds {entry.queries}/ and {entry.refs}/")
            if final.exists():
                raise VprError(f"{final} exists but lacks {entry.queries}/ or {entry.refs}/; move it away and retry")
            final.parent.mkdir(parents=True, exist_ok=True)
            os.replace(root, final)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        return final
    raise VprError(f"could not fetch dataset {entry.name}: " + "; ".join(errors))
