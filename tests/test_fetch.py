"""`vpr fetch` against a local HTTP server (127.0.0.1, in a thread) serving archives the test builds."""

from __future__ import annotations

import hashlib
import io
import tarfile
import threading
import zipfile
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest
from click.testing import CliRunner

from vpr_analytics.cli.main import cli
from vpr_analytics.datasets.fetch import download, fetch, safe_unpack
from vpr_analytics.datasets.registry import get_entry
from vpr_analytics.errors import VprError


class Server:
    """Serves `files` (path -> bytes), honouring `Range: bytes=N-` unless `ranges` is False."""

    def __init__(self) -> None:
        self.files: dict[str, bytes] = {}
        self.ranges = True
        self.requests: list[tuple[str, str | None]] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:  # noqa: N802 - http.server's name
                outer.requests.append((self.path, self.headers.get("Range")))
                body = outer.files.get(self.path)
                if body is None:
                    self.send_error(404)
                    return
                start = 0
                rng = self.headers.get("Range")
                if rng and outer.ranges:
                    start = int(rng.removeprefix("bytes=").split("-")[0])
                    if start >= len(body):
                        self.send_error(416)
                        return
                    self.send_response(206)
                    self.send_header("Content-Range", f"bytes {start}-{len(body) - 1}/{len(body)}")
                else:
                    self.send_response(200)
                self.send_header("Content-Length", str(len(body) - start))
                self.end_headers()
                self.wfile.write(body[start:])

            def log_message(self, *args: object) -> None:
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def server():
    s = Server()
    yield s
    s.close()


def gardens_zip(top: str = "GardensPoint/") -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for side in ("day_right", "night_right"):
            for i in range(3):
                zf.writestr(f"{top}{side}/Image{i:03d}.jpg", b"x" * (1000 + i))
        zf.writestr(f"{top}README.txt", "GardensPoint test archive")
    return buf.getvalue()


def registry_for(tmp_path: Path, url: str, sha: str | None) -> Path:
    path = tmp_path / "reg.toml"
    sha_line = f'sha256 = "{sha}"\n' if sha else ""
    path.write_text(f'[datasets.gp]\nextends = "gardens"\n\n[[datasets.gp.sources]]\nurl = "{url}"\n{sha_line}')
    return path


def test_fetch_success_via_cli(server, tmp_path):
    data = gardens_zip()
    server.files["/gp.zip"] = data
    reg = registry_for(tmp_path, server.url + "/gp.zip", hashlib.sha256(data).hexdigest())
    dest = tmp_path / "raw"
    result = CliRunner().invoke(cli, ["fetch", "gp", "--dest", str(dest), "--registry", str(reg), "--quiet"])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (dest / "GardensPoint" / "day_right").iterdir()) == [
        "Image000.jpg", "Image001.jpg", "Image002.jpg"]
    assert (dest / "GardensPoint" / "night_right" / "Image002.jpg").stat().st_size == 1002
    assert not list(dest.glob(".unpack-*"))
    # a second fetch finds the folder and downloads nothing
    n = len(server.requests)
    assert fetch(get_entry("gp", [reg]), dest, progress=False) == dest / "GardensPoint"
    assert len(server.requests) == n


def test_archive_without_top_folder_lands_in_the_registry_folder(server, tmp_path):
    server.files["/flat.zip"] = gardens_zip(top="")
    reg = registry_for(tmp_path, server.url + "/flat.zip", None)
    assert fetch(get_entry("gp", [reg]), tmp_path / "raw", progress=False) == tmp_path / "raw" / "GardensPoint"
    assert (tmp_path / "raw" / "GardensPoint" / "day_right" / "Image000.jpg").is_file()


def test_resume_after_truncated_partial_file(server, tmp_path):
    data = gardens_zip()
    server.files["/gp.zip"] = data
    target = tmp_path / "dl" / "gp.zip"
    target.parent.mkdir()
    half = len(data) // 2
    (target.parent / "gp.zip.part").write_bytes(data[:half])  # an interrupted earlier download
    download(server.url + "/gp.zip", target, sha256=hashlib.sha256(data).hexdigest(), progress=False)
    assert server.requests[-1] == ("/gp.zip", f"bytes={half}-")
    assert target.read_bytes() == data and not (target.parent / "gp.zip.part").exists()


def test_server_ignoring_range_restarts_from_scratch(server, tmp_path):
    data = gardens_zip()
    server.files["/gp.zip"] = data
    server.ranges = False
    target = tmp_path / "gp.zip"
    (tmp_path / "gp.zip.part").write_bytes(b"garbage that must not be kept")
    download(server.url + "/gp.zip", target, progress=False)
    assert target.read_bytes() == data


def test_bad_checksum_is_refused_and_deleted(server, tmp_path):
    server.files["/gp.zip"] = gardens_zip()
    reg = registry_for(tmp_path, server.url + "/gp.zip", "0" * 64)
    with pytest.raises(VprError, match="checksum mismatch: sha256 [0-9a-f]{64}, the registry expects 0{64}"):
        fetch(get_entry("gp", [reg]), tmp_path / "raw", progress=False)
    assert not (tmp_path / "raw" / "GardensPoint").exists()
    assert not list((tmp_path / "raw" / ".downloads").iterdir())


def test_http_error_is_one_line(server, tmp_path):
    reg = registry_for(tmp_path, server.url + "/missing.zip", None)
    result = CliRunner().invoke(cli, ["fetch", "gp", "--dest", str(tmp_path), "--registry", str(reg), "--quiet"])
    assert result.exit_code == 1 and isinstance(result.exception, VprError) and "HTTP 404" in str(result.exception)


def _zip_with(name: str) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("GardensPoint/day_right/Image000.jpg", b"x")
        zf.writestr(name, b"evil")
    return buf.getvalue()


def _tar_with(member: tarfile.TarInfo, data: bytes = b"") -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tf:
        ok = tarfile.TarInfo("GardensPoint/day_right/Image000.jpg")
        ok.size = 1
        tf.addfile(ok, io.BytesIO(b"x"))
        tf.addfile(member, io.BytesIO(data) if data else None)
    return buf.getvalue()


def _link(name: str, target: str, kind: bytes = tarfile.SYMTYPE) -> tarfile.TarInfo:
    info = tarfile.TarInfo(name)
    info.type = kind
    info.linkname = target
    return info


def _file(name: str) -> tarfile.TarInfo:
    info = tarfile.TarInfo(name)
    info.size = 4
    return info


@pytest.mark.parametrize(("archive", "message"), [
    (lambda: _zip_with("../evil.txt"), "refuses member '../evil.txt'"),
    (lambda: _zip_with("/tmp/evil.txt"), "refuses member '/tmp/evil.txt'"),
    (lambda: _zip_with("GardensPoint/../../evil.txt"), "outside the destination"),
    (lambda: _tar_with(_file("../evil.txt"), b"evil"), "refuses member '../evil.txt'"),
    (lambda: _tar_with(_link("GardensPoint/passwd", "/etc/passwd")), "refuses link 'GardensPoint/passwd'"),
    (lambda: _tar_with(_link("GardensPoint/up", "../../outside")), "points outside the destination"),
    (lambda: _tar_with(_link("GardensPoint/hard", "../outside", tarfile.LNKTYPE)), "points outside the destination"),
])
def test_escaping_members_are_refused_before_writing(tmp_path, archive, message):
    path = tmp_path / "evil.archive"
    path.write_bytes(archive())
    dest = tmp_path / "box" / "dest"
    with pytest.raises(VprError, match=message):
        safe_unpack(path, dest)
    assert not any(dest.rglob("*"))  # nothing unpacked, not even the harmless member
    assert not (tmp_path / "evil.txt").exists() and not (tmp_path / "box" / "evil.txt").exists()


def test_link_inside_destination_is_allowed(tmp_path):
    path = tmp_path / "ok.tar.gz"
    path.write_bytes(_tar_with(_link("GardensPoint/day_right/alias.jpg", "Image000.jpg")))
    safe_unpack(path, tmp_path / "dest")
    assert (tmp_path / "dest" / "GardensPoint" / "day_right" / "alias.jpg").read_bytes() == b"x"


def test_no_downloadable_source(tmp_path):
    with pytest.raises(VprError, match="no downloadable source.*bit.ly"):
        fetch(get_entry("nordland"), tmp_path, progress=False)


def test_size_arguments():
    from vpr_analytics.limits import parse_bytes

    assert parse_bytes("1000") == 1000
    assert parse_bytes("5K") == 5 * 1024 and parse_bytes("1.5GiB") == 3 * 2**29 and parse_bytes("20g") == 20 * 2**30
    with pytest.raises(VprError, match="--max-bytes: 'lots' is not a size"):
        parse_bytes("lots")


def test_max_bytes_bounds_the_download(server, tmp_path):
    server.files["/gp.zip"] = gardens_zip()
    reg = registry_for(tmp_path, server.url + "/gp.zip", None)
    with pytest.raises(VprError, match="the server announces .* more than --max-bytes allows"):
        download(server.url + "/gp.zip", tmp_path / "gp.zip", progress=False, max_bytes=100)
    assert not (tmp_path / "gp.zip.part").exists()
    assert fetch(get_entry("gp", [reg]), tmp_path / "raw", progress=False, max_bytes=10**6).is_dir()
