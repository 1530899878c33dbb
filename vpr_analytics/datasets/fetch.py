"""`vpr fetch`: download a registered dataset, resume, verify, unpack safely.

Downloads go to `DEST/.downloads/<file>.part`; an interrupted download resumes with an
HTTP Range request (a server that ignores it is read again from the start). When the
registry gives a sha256 the file must match it. Archives (zip, tar, tar.gz/bz2/xz) are
checked member by member before anything is written: absolute names, `..` components,
links pointing outside the destination and special files are refused. The dataset
folder found inside is moved to `DEST/<first registry folder>`.

What a fetch writes is bounded (docs/methods.md §8): the unpacked members by a limit
(`--max-bytes`, else the source's declared `unpacked_bytes`, else DEFAULT_MAX_BYTES), the
download by the same limit plus 10% and 1 MiB. A zip member's declared size may be at most `--max-ratio` times
its compressed size and the members' sizes must add up to within the limit before
anything is written; then the bytes each member really inflates to are counted while
they are written. A tar's decompressed stream may grow to at most `--max-ratio` times
the archive, counted as it is read, so a bomb stops there.
"""

from __future__ import annotations

import bz2
import gzip
import hashlib
import lzma
import os
import shutil
import stat
import sys
import tarfile
import urllib.error
import urllib.parse
import urllib.request
import zipfile
import zlib
from pathlib import Path, PurePosixPath
from typing import IO

from ..errors import VprError
from ..limits import DEFAULT_MAX_BYTES, MAX_RATIO, CountingReader, check_ratio, shown_bytes
from .registry import DatasetEntry, Source

CHUNK = 1 << 16
TIMEOUT = 60


def download(url: str, target: Path, *, sha256: str | None = None, progress: bool = True,
             max_bytes: int | None = None) -> Path:
    """Download `url` to `target` (resuming `target.part`), verify `sha256` if given.

    More than `max_bytes` (a server announcing or sending more) stops the download and
    deletes the partial file.
    """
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
            if max_bytes is not None and total is not None and total > max_bytes:
                part.unlink(missing_ok=True)
                raise VprError(f"download of {url}: the server announces {shown_bytes(total)}, more than "
                               f"--max-bytes allows ({shown_bytes(max_bytes)})")
            from tqdm import tqdm

            with open(part, "ab" if resumed else "wb") as fh, tqdm(
                total=total, initial=have, unit="B", unit_scale=True, unit_divisor=1024, desc=target.name,
                file=sys.stderr, leave=False, disable=not progress or not sys.stderr.isatty(),
            ) as bar:
                try:
                    while chunk := response.read(CHUNK):
                        fh.write(chunk)
                        bar.update(len(chunk))
                        if max_bytes is not None and fh.tell() > max_bytes:
                            fh.close()
                            part.unlink(missing_ok=True)
                            raise VprError(f"download of {url}: more than {shown_bytes(max_bytes)} (--max-bytes); "
                                           "the partial download was deleted")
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


def safe_unpack(archive: Path, dest: Path, *, max_bytes: int = DEFAULT_MAX_BYTES,
                max_ratio: float = MAX_RATIO) -> None:
    """Unpack a zip or tar archive into `dest` after checking every member (see module docstring).

    The sizes the members declare must fit within `max_bytes` and the free space of `dest`
    (a zip bomb or a header claiming terabytes is refused before anything is written), and
    what is really inflated is counted against the same bounds; a corrupt archive is a
    VprError, whatever the decompressor raised.
    """
    dest.mkdir(parents=True, exist_ok=True)
    try:
        _unpack(archive, dest, max_bytes, max_ratio)
    except VprError:
        raise
    except OSError as exc:  # a full disk, or a decompressor's "invalid data stream"
        raise VprError(f"{archive}: cannot unpack ({exc.strerror or _first_line(exc)})") from None
    except Exception as exc:  # zipfile / tarfile / zlib / lzma on hostile bytes
        raise VprError(f"{archive}: corrupt archive ({type(exc).__name__}: {_first_line(exc)})") from None


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return lines[0] if lines else type(exc).__name__


def _check_space(archive: Path, dest: Path, total: int, max_bytes: int) -> None:
    if total > max_bytes:
        raise VprError(f"{archive}: members declare {shown_bytes(total)} in all, more than --max-bytes allows "
                       f"({shown_bytes(max_bytes)}); nothing was unpacked")
    free = shutil.disk_usage(dest).free
    if total > free:
        raise VprError(f"{archive}: members declare {total} bytes in all but {dest} has only {free} bytes free")


def _unpack(archive: Path, dest: Path, max_bytes: int, max_ratio: float) -> None:
    if zipfile.is_zipfile(archive):
        with zipfile.ZipFile(archive) as zf:
            _unpack_zip(archive, zf, dest, max_bytes, max_ratio)
        return
    with open(archive, "rb") as raw:
        _unpack_tar(archive, raw, dest, max_bytes, max_ratio)


def _unpack_zip(archive: Path, zf: zipfile.ZipFile, dest: Path, max_bytes: int, max_ratio: float) -> None:
    infos = zf.infolist()
    names = []
    for info in infos:
        names.append(_check_name(archive, info.filename))
        if stat.S_ISLNK(info.external_attr >> 16):
            raise VprError(f"{archive}: refuses member {info.filename!r}: symbolic links are not unpacked")
        check_ratio(f"{archive}: member {info.filename!r}", info.file_size, info.compress_size, max_ratio)
    _check_space(archive, dest, sum(info.file_size for info in infos), max_bytes)
    written = 0
    for info, name in zip(infos, names, strict=True):
        target = dest.joinpath(*name.parts)
        if info.is_dir():
            target.mkdir(parents=True, exist_ok=True)
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        with zf.open(info) as member, open(target, "wb") as out:
            # zipfile stops a member at its declared size (then its CRC check fails): counted here too
            reader = CountingReader(member, info.file_size, f"{archive}: member {info.filename!r}")
            while chunk := reader.read(CHUNK):
                written += len(chunk)
                if written > max_bytes:
                    raise VprError(f"{archive}: unpacks to more than {shown_bytes(max_bytes)} (--max-bytes)")
                out.write(chunk)


class _BoundedStream:
    """A tar stream (seekable like GzipFile) that may not grow beyond `limit` bytes.

    Seeking forward in a compressed stream decompresses up to there, so seeks are bounded too.
    """

    def __init__(self, raw: object, limit: int, what: str, compressed: bool):
        self.raw, self.limit, self.what, self.compressed = raw, limit, what, compressed

    def _past(self, end: int) -> None:
        if end > self.limit:
            if self.compressed:
                raise VprError(f"{self.what}: decompresses to more than {shown_bytes(self.limit)}, --max-ratio times "
                               "the archive's size (a decompression bomb?); nothing was unpacked")
            raise VprError(f"{self.what}: a member's header points past the end of the archive ({self.limit} bytes); "
                           "truncated or corrupt")

    def read(self, n: int = -1) -> bytes:
        at = self.raw.tell()  # type: ignore[attr-defined]
        want = self.limit - at + 1 if n is None or n < 0 else n
        data: bytes = self.raw.read(max(0, min(want, self.limit - at + 1)))  # type: ignore[attr-defined]
        self._past(at + len(data))
        return data

    def seek(self, pos: int, whence: int = 0) -> int:
        if whence == 0:
            self._past(pos)
        new: int = self.raw.seek(pos, whence)  # type: ignore[attr-defined]
        self._past(new)
        return new

    def tell(self) -> int:
        return int(self.raw.tell())  # type: ignore[attr-defined]


def _decompressed(raw: IO[bytes]) -> object:
    magic = raw.read(6)
    raw.seek(0)
    if magic.startswith(b"\x1f\x8b"):
        return gzip.GzipFile(fileobj=raw)
    if magic.startswith(b"BZh"):
        return bz2.BZ2File(raw)
    if magic.startswith(b"\xfd7zXZ\x00"):
        return lzma.LZMAFile(raw)
    return raw


def _unpack_tar(archive: Path, raw: IO[bytes], dest: Path, max_bytes: int, max_ratio: float) -> None:
    size = raw.seek(0, os.SEEK_END)
    raw.seek(0)
    stream = _decompressed(raw)
    limit = size if stream is raw else int(max_ratio * max(size, 1))
    try:
        tf = tarfile.open(fileobj=_BoundedStream(stream, limit, str(archive), stream is not raw), mode="r:")  # type: ignore[call-overload]
    except (tarfile.TarError, OSError, EOFError, zlib.error) as exc:
        raise VprError(f"{archive}: neither a zip nor a tar archive ({_first_line(exc)})") from None
    with tf:
        members = tf.getmembers()
        for m in members:
            name = _check_name(archive, m.name)
            if m.issym() or m.islnk():
                _check_link(archive, name, m.linkname if m.issym() else "/".join([".."] * (len(name.parts) - 1) + [m.linkname]))
            elif not (m.isfile() or m.isdir()):
                raise VprError(f"{archive}: refuses member {m.name!r}: special files are not unpacked")
        # a tar member's data is exactly its declared size (tarfile refuses a short one), and
        # the stream it comes from is bounded above: the sum is what will be written
        _check_space(archive, dest, sum(m.size for m in members if m.isfile()), max_bytes)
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


def fetch(entry: DatasetEntry, dest: Path, *, source: int | None = None, progress: bool = True,
          max_bytes: int | None = None, max_ratio: float = MAX_RATIO) -> Path:
    """Download, verify and unpack the dataset into `dest/<folder>`; the folder it ends in.

    `max_bytes` bounds the unpacked data (default: the source's declared `unpacked_bytes`,
    else DEFAULT_MAX_BYTES), and the download to 10% + 1 MiB more; `max_ratio` bounds each
    member's compression.
    """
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
        limit = max_bytes or src.unpacked_bytes or DEFAULT_MAX_BYTES
        try:  # an archive of incompressible files is a little larger than what it unpacks to
            path = download(src.url, target, sha256=src.sha256, progress=progress,
                            max_bytes=limit + limit // 10 + (1 << 20))
        except VprError as exc:
            errors.append(str(exc))
            continue
        staging = dest / f".unpack-{entry.name}"
        shutil.rmtree(staging, ignore_errors=True)
        try:
            safe_unpack(path, staging, max_bytes=limit, max_ratio=max_ratio)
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
