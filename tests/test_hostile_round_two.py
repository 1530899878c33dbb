"""Hostile input, round two (issue 15): bombs, ambiguous files and escapes.

Each of the issue's eight attacks, and variants of each, builds its own hostile file and
runs the real `vpr`. A refused input must end in one line `Error: <file>: <problem>` on
stderr, exit status 1, the lake's files byte-for-byte as they were (every file hashed),
and nothing new outside the lake or the fetch destination. The bombs run through `main()`
in a fresh process whose peak resident memory (ru_maxrss) must stay within 100 MB of the
same command's peak on a tiny valid file, measured in the same test run.

Set VPR_ATTACK_REPORT=FILE to have every attack's error line and peak memory written there
as JSON (the numbers quoted in the issue's closing note).
"""

from __future__ import annotations

import io
import json
import os
import pickle
import shutil
import struct
import tarfile
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from fuzz_helpers import assert_main_failed_cleanly, listing, npy_bytes, npy_with_header, run_measured
from mat_files import (
    HEADER_V5,
    deflated,
    element,
    logical_matrix,
    matrix,
    save_v73,
    struct_chunks,
    struct_of,
    zeros_matrix_chunks,
)
from test_hostile_input import SIM, Workspace, vprbench_gt, vprbench_precomputed
from test_lake import snapshot

from vpr_analytics.engine import Engine

try:
    from numpy._core.multiarray import _reconstruct
except ImportError:  # pragma: no cover - numpy 1.x
    from numpy.core.multiarray import _reconstruct  # type: ignore[no-redef]

MARGIN_MB = 100  # a bomb may take at most this much more than the same command on a tiny valid file
REPORT: list[dict] = []


# --- running one attack --------------------------------------------------------------------------

def attack(ws: Workspace, name: str, args: list, *, lake: bool = True) -> tuple[str, float]:
    """`vpr ARGS` in a fresh process: one Error line, exit 1, lake and surroundings unchanged.

    Returns the error line and the process's peak memory in MB.
    """
    lake_before = snapshot(ws.lake) if ws.lake.exists() else None
    skip = (ws.lake, ws.dest)
    outside_before = listing(ws.root.parents[3], skip=skip)
    proc, peak = run_measured(["--lake", ws.lake, *args] if lake else args, cwd=ws.root)
    assert_main_failed_cleanly(proc)
    assert (snapshot(ws.lake) if ws.lake.exists() else None) == lake_before, "a failed command changed the lake"
    assert listing(ws.root.parents[3], skip=skip) == outside_before, "a file was written outside the lake"
    error = proc.stderr.strip()
    REPORT.append({"attack": name, "error": error, "peak_mb": round(peak, 1)})
    return error, peak


class Baselines:
    """Peak memory of each command on a tiny valid file, measured once per test run."""

    def __init__(self, root: Path):
        self.root = root
        self.peaks: dict[str, float] = {}

    def peak(self, kind: str) -> float:
        if kind not in self.peaks:
            ws = Workspace(self.root / kind / "a" / "b" / "c" / "ws")
            proc, peak = run_measured(["--lake", ws.lake, *VALID[kind](ws)], cwd=ws.root)
            assert proc.returncode == 0, proc.stderr
            self.peaks[kind] = peak
            REPORT.append({"attack": f"baseline: {kind} on a tiny valid file", "error": "", "peak_mb": round(peak, 1)})
        return self.peaks[kind]


@pytest.fixture(scope="module")
def baselines(tmp_path_factory):
    return Baselines(tmp_path_factory.mktemp("baselines"))


@pytest.fixture(scope="module", autouse=True)
def report_file():
    yield
    target = os.environ.get("VPR_ATTACK_REPORT")
    if target:
        with open(target, "a") as fh:
            for row in REPORT:
                fh.write(json.dumps(row) + "\n")


@pytest.fixture
def ws(tmp_path):
    return Workspace(tmp_path / "a" / "b" / "c" / "ws", base_lake=True)


def bounded(peak: float, baselines: Baselines, kind: str) -> None:
    base = baselines.peak(kind)
    assert peak <= base + MARGIN_MB, f"peak {peak:.0f} MB, the same command on a tiny valid file {base:.0f} MB"


# --- hostile and valid files ---------------------------------------------------------------------

class _Reduced:
    """Pickles as `func(*args)` followed by BUILD `state`: numpy's own form, with any values."""

    def __init__(self, func, args, state):
        self.func, self.args, self.state = func, args, state

    def __reduce__(self):
        return self.func, self.args, self.state


def object_array_pickle(dtype_obj, shape: tuple[int, ...] = (1,), elements: list | None = None) -> bytes:
    """numpy's pickle of an array of `dtype_obj` (a dtype, or a _Reduced standing for one)."""
    state = (1, shape, dtype_obj, False, elements if elements is not None else [1.0])
    return pickle.dumps(_Reduced(_reconstruct, (np.ndarray, (0,), b"b"), state), protocol=2)


def subarray_npy(dims: tuple[int, int]) -> bytes:
    """A .npy whose one object element has the sub-array dtype ('O', dims): dims[0] * dims[1] pointers."""
    return npy_with_header({"descr": "|O", "fortran_order": False, "shape": (1,)},
                           object_array_pickle(np.dtype(("O", dims))))


def lying_dtype_npy(dims: tuple[int, int]) -> bytes:
    """A dtype BUILT with itemsize 8 but a ('O', dims) sub-array: numpy itself refuses to make it directly."""
    fake = _Reduced(np.dtype, ("V8", False, True), (3, "|", (np.dtype("O"), dims), None, None, 8, 1, 63))
    return npy_with_header({"descr": "|O", "fortran_order": False, "shape": (1,)}, object_array_pickle(fake))


def shared_list_npy(n: int) -> bytes:
    """VPR-Bench's 6-element array whose matrix is one n-float list referenced n times (n x n from ~10 n bytes)."""
    arr = np.empty(6, dtype=object)
    arr[:] = [np.arange(n), np.zeros(n), np.zeros(n), 7777777, 0.5, 0.25]
    raw = pickle.dumps(arr, protocol=2)
    marker = pickle.dumps(7777777, protocol=2)[2:-1]
    inner = b"(" + b"G?\xf0\x00\x00\x00\x00\x00\x00" * n + b"lq\x01"  # a list of n floats, memo 1
    outer = b"(" + b"h\x01" * n + b"l"  # n references to it
    return npy_with_header({"descr": "|O", "fortran_order": False, "shape": (6,)},
                           raw.replace(marker, inner + b"0" + outer, 1))


def vprbench_tree(root: Path, *, matches: bytes | None = None, gt: bytes | None = None, n: int = 3) -> Path:
    sim = SIM[:n, :n] if n <= 3 else np.eye(n)
    (root / "datasets" / "ds").mkdir(parents=True)
    (root / "datasets" / "ds" / "ground_truth_new.npy").write_bytes(
        gt if gt is not None else npy_bytes(vprbench_gt([[i] for i in range(n)])))
    folder = root / "precomputed_matches" / "ds" / "tech"
    folder.mkdir(parents=True)
    (folder / "precomputed_data_corrected.npy").write_bytes(
        matches if matches is not None else npy_bytes(vprbench_precomputed(sim)))
    return root


def _npy_header(shape: tuple[int, ...]) -> bytes:
    fh = io.BytesIO()
    np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False, "shape": shape})
    return fh.getvalue()


def zeros_member(zf: zipfile.ZipFile, name: str, n_bytes: int, header: bytes = b"") -> None:
    """A deflated member of `header` then `n_bytes` zeros, written in chunks (no big buffer)."""
    with zf.open(name, "w") as out:
        out.write(header)
        chunk = bytes(1 << 20)
        while n_bytes > 0:
            out.write(chunk[:min(n_bytes, len(chunk))])
            n_bytes -= len(chunk)


def npz_bomb(bomb_bytes: int = 400_000_000) -> bytes:
    """A ~390 KB .npz: a tiny matrix `a` and a member `bomb` of 400 MB of zeros (deflate's ~1030:1)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        zf.writestr("a.npy", npy_bytes(SIM))
        zeros_member(zf, "bomb.npy", bomb_bytes, _npy_header((bomb_bytes // 8,)))
    return buf.getvalue()


def claim_size(data: bytes, member: str, claimed: int) -> bytes:
    """`data` with `member`'s uncompressed size in its local and central headers set to `claimed`."""
    buf = bytearray(data)
    name = member.encode()
    for signature, size_at, name_len_at, name_at in ((b"PK\x03\x04", 22, 26, 30), (b"PK\x01\x02", 24, 28, 46)):
        at = buf.find(signature)
        while at >= 0:
            n = struct.unpack("<H", buf[at + name_len_at:at + name_len_at + 2])[0]
            if buf[at + name_at:at + name_at + n] == name:
                buf[at + size_at:at + size_at + 4] = struct.pack("<I", claimed)
            at = buf.find(signature, at + 4)
    return bytes(buf)


def zip_bomb(n_bytes: int = 101 << 20) -> bytes:
    """The issue's fetch bomb: ~100 KB that unpacks to 101 MB, with the dataset's folders beside it."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        zf.writestr("ds/queries/1.png", b"x")
        zf.writestr("ds/refs/1.png", b"y")
        zeros_member(zf, "ds/refs/big.bin", n_bytes)
    return buf.getvalue()


def tar_bomb(n_bytes: int = 200 << 20) -> bytes:
    """A tar.gz whose one big member is `n_bytes` zeros (gzip's ~1030:1), built in chunks."""
    raw = io.BytesIO()
    with gzip_writer(raw) as gz, tarfile.open(fileobj=gz, mode="w|") as tf:
        for name, data in (("ds/queries/1.png", b"x"), ("ds/refs/1.png", b"y")):
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tf.addfile(info, io.BytesIO(data))
        info = tarfile.TarInfo("ds/refs/big.bin")
        info.size = n_bytes
        tf.addfile(info, _Zeros(n_bytes))
    return raw.getvalue()


def gzip_writer(raw: io.BytesIO):
    import gzip

    return gzip.GzipFile(fileobj=raw, mode="wb", compresslevel=9)


class _Zeros(io.RawIOBase):
    def __init__(self, n: int):
        self.left = n

    def read(self, size: int = -1) -> bytes:
        k = self.left if size < 0 else min(size, self.left)
        self.left -= k
        return bytes(k)


def fetch_registry(ws: Workspace, archive: bytes, suffix: str, **source: object) -> Path:
    """A registry whose dataset `fz` (folder `ds`) downloads `archive` from a file:// URL."""
    path = ws.write("ds" + suffix, archive)
    extra = "".join(f", {k} = {json.dumps(v)}" for k, v in source.items())
    return ws.write("registry.toml", (
        '[datasets.fz]\ntitle = "Fuzz"\nfolders = ["ds"]\nqueries = "queries"\nrefs = "refs"\n'
        f'gt = {{ rule = "tolerance", n = 1 }}\nsources = [{{ url = "{path.as_uri()}"{extra} }}]\n'))


def png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png(width: int, height: int, rows: int | None = None) -> bytes:
    """An RGB PNG of zeros, `rows` of its scanlines present (all by default): a real image, or truncated."""
    row = bytes(1 + 3 * width)  # filter byte 0, then the pixels
    deflate = zlib.compressobj(9)
    body = b"".join(deflate.compress(row) for _ in range(height if rows is None else rows))
    body += deflate.flush() if rows is None else b""
    return (b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + png_chunk(b"IDAT", body) + (png_chunk(b"IEND", b"") if rows is None else b""))


def gardens(ws: Workspace, hostile: bytes | None = None) -> Path:
    """A GardensPoint-layout folder of three small PNG frames a side; `hostile` replaces night frame 1."""
    import cv2

    data = ws.inputs / "raw"
    shutil.rmtree(data, ignore_errors=True)
    rng = np.random.default_rng(0)
    for side in ("day_right", "night_right"):
        (data / "GardensPoint" / side).mkdir(parents=True)
        for i in range(3):
            ok, encoded = cv2.imencode(".png", rng.integers(0, 256, (48, 64, 3), dtype=np.uint8))
            (data / "GardensPoint" / side / f"Image{i:03d}.png").write_bytes(encoded.tobytes())
    if hostile is not None:
        (data / "GardensPoint" / "night_right" / "Image001.png").write_bytes(hostile)
    return data


def _object_sim_npy() -> bytes:
    return npy_bytes(SIM.astype(object))


VALID = {
    "ingest matrix (.npy object array)": lambda ws: ["ingest", "matrix", ws.write("ok.npy", _object_sim_npy()),
                                                     "-d", "tiny", "-t", "t", "--gt-tolerance", "0"],
    "ingest matrix (.npz)": lambda ws: ["ingest", "matrix", ws.write("ok.npz", _npz_bytes()), "--key", "a",
                                        "-d", "tiny", "-t", "t", "--gt-tolerance", "0"],
    "ingest descriptors (.mat)": lambda ws: ["ingest", "descriptors", "-d", "tiny", "-t", "t", "--queries",
                                             ws.write("q.mat", _valid_mat()), "--refs", ws.write("r.npy", npy_bytes(SIM)),
                                             "--gt-tolerance", "0"],
    "ingest matrix --gt (.mat)": lambda ws: ["ingest", "matrix", ws.write("ok.npy", npy_bytes(SIM)), "-d", "tiny",
                                             "-t", "t", "--gt", _valid_gt_mat(ws)],
    "ingest tutorial (.mat)": lambda ws: ["ingest", "tutorial", _tutorial_folder(ws), "-d", "tiny"],
    "ingest vprbench": lambda ws: ["ingest", "vprbench", vprbench_tree(ws.inputs / "tree"), "-d", "ds"],
    "fetch": lambda ws: ["fetch", "fz", "--dest", ws.dest, "-q", "--registry", fetch_registry(ws, _valid_zip(), ".zip")],
    "ingest images": lambda ws: ["ingest", "images", "-d", "gardens", "--data-dir", gardens(ws), "-t", "sad", "-q"],
}


def _npz_bytes() -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, a=SIM, b=SIM)
    return buf.getvalue()


def _valid_zip() -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("ds/queries/1.png", b"x")
        zf.writestr("ds/refs/1.png", b"y")
    return buf.getvalue()


_mat_element = element
MAT_HEADER = HEADER_V5


def mat_cell_bomb(rows: int, cols: int) -> bytes:
    """A ~100-byte v5 .mat declaring a rows x cols cell array (scipy would allocate it first)."""
    body = (_mat_element(6, struct.pack("<II", 1, 0)) + _mat_element(5, struct.pack("<ii", rows, cols))
            + _mat_element(1, b"c"))
    return MAT_HEADER + _mat_element(14, body)


def mat_zeros_bomb(rows: int, cols: int) -> bytes:
    """A v5 .mat whose one compressed variable is a rows x cols double matrix of zeros (~1030:1)."""
    n = rows * cols * 8
    head = (_mat_element(6, struct.pack("<II", 6, 0)) + _mat_element(5, struct.pack("<ii", rows, cols))
            + _mat_element(1, b"d") + struct.pack("<II", 9, n))
    deflate = zlib.compressobj(9)
    parts = [deflate.compress(struct.pack("<II", 14, len(head) + n) + head)]
    chunk = bytes(1 << 20)
    for start in range(0, n, len(chunk)):
        parts.append(deflate.compress(chunk[:min(len(chunk), n - start)]))
    compressed = b"".join(parts) + deflate.flush()
    return MAT_HEADER + struct.pack("<II", 15, len(compressed)) + compressed


def _valid_mat() -> bytes:
    import scipy.io

    buf = io.BytesIO()
    scipy.io.savemat(buf, {"d": SIM}, do_compression=True)
    return buf.getvalue()


GT_QR = SIM > 0.5  # a GT for SIM's 3 queries x 4 refs


def _valid_gt_mat(ws: Workspace) -> Path:
    import scipy.io

    path = ws.inputs / "gt_ok.mat"
    scipy.io.savemat(path, {"GT": {"GThard": GT_QR.T}}, do_compression=True)  # VPR_Tutorial's R x Q
    return path


def _tutorial_folder(ws: Workspace, gt: bytes | None = None) -> Path:
    """A VPR_Tutorial folder: gt.mat (the valid GT, or `gt`) and S_t.npy, S as refs x queries."""
    import scipy.io

    folder = ws.inputs / "tutorial"
    folder.mkdir(exist_ok=True)
    if gt is None:
        scipy.io.savemat(folder / "gt.mat", {"GT": {"GThard": GT_QR.T, "GTsoft": GT_QR.T}}, do_compression=True)
    else:
        (folder / "gt.mat").write_bytes(gt)
    np.save(folder / "S_t.npy", SIM.T)
    return folder


def matrix_args(path: Path, *extra: str) -> list:
    return ["ingest", "matrix", path, "-d", "d", "-t", "t", "--gt-tolerance", "0", *extra]


# --- 1. pickled object arrays whose dtype asks for gigabytes ---------------------------------------

@pytest.mark.parametrize("dims", [(16384, 8192), (100000, 100000)], ids=["1GB", "80GB"])
def test_1_subarray_dtype_in_a_pickled_npy(ws, baselines, dims):
    # the 320-byte .npy: one object element of dtype ('O', (16384, 8192)) made numpy
    # allocate 1.3 GB before refusing it; (100000, 100000) only fits through a BUILT dtype whose
    # itemsize lies (8 bytes), which numpy would expand to 80 GB
    raw = subarray_npy(dims) if dims == (16384, 8192) else lying_dtype_npy(dims)
    path = ws.write("bomb.npy", raw)
    error, peak = attack(ws, f"1: pickled .npy, sub-array dtype ('O', {dims})", matrix_args(path))
    need = dims[0] * dims[1] * 8
    assert error.startswith(f"Error: {path}: an array of shape (1,) and dtype ('O', {dims}) needs {need} bytes")
    assert "refused before allocating it" in error
    bounded(peak, baselines, "ingest matrix (.npy object array)")


def test_1_variant_ground_truth_new_npy_goes_through_the_same_loader(ws, baselines):
    tree = vprbench_tree(ws.inputs / "tree", gt=subarray_npy((16384, 8192)))
    gt = tree / "datasets" / "ds" / "ground_truth_new.npy"
    error, peak = attack(ws, "1 variant: ground_truth_new.npy with a sub-array dtype", ["ingest", "vprbench", tree,
                                                                                         "-d", "ds"])
    assert error.startswith(f"Error: {gt}: an array of shape (1,) and dtype ('O', (16384, 8192)) needs 1073741824 bytes")
    bounded(peak, baselines, "ingest vprbench")


def test_1_variant_one_list_referenced_n_times(ws, baselines):
    # nested data: a 20000-float list referenced 20000 times is a 20000 x 20000 "matrix" from 700 KB;
    # before, this ingested 400 million score rows at a 5 GB peak
    n = 20000
    tree = vprbench_tree(ws.inputs / "tree", matches=shared_list_npy(n), n=3)
    path = tree / "precomputed_matches" / "ds" / "tech" / "precomputed_data_corrected.npy"
    error, peak = attack(ws, "1 variant: VPR-Bench matrix as one list referenced 20000 times",
                         ["ingest", "vprbench", tree, "-d", "ds"])
    assert error.startswith(f"Error: {path}: the pickled data implies {n * n + 4 * n + 4} elements (shared lists "
                            "counted at every use), more than the file's bytes can hold")
    bounded(peak, baselines, "ingest vprbench")


def test_1_memo_index_of_a_9_byte_pickle_allocates_nothing(ws, baselines):
    # C's unpickler grows its memo to the index a PUT names (2 GB for index 2**27); the restricted
    # one keeps a dict. The array after it is valid, so the ingest succeeds, at a normal peak
    body = pickle.dumps(SIM.astype(object), protocol=2)
    raw = npy_with_header({"descr": "|O", "fortran_order": False, "shape": (3, 4)},
                          b"\x80\x02N" + b"r" + struct.pack("<I", 2**27) + b"0" + body[2:])
    proc, peak = run_measured(["--lake", ws.lake, *matrix_args(ws.write("memo.npy", raw))], cwd=ws.root)
    assert proc.returncode == 0, proc.stderr
    REPORT.append({"attack": "1 extra: PUT at memo index 2**27 before a valid array (accepted)", "error": "",
                   "peak_mb": round(peak, 1)})
    bounded(peak, baselines, "ingest matrix (.npy object array)")


# --- 2. .npz members inflated although nobody asked for them ---------------------------------------

def test_2_npz_bomb_with_a_missing_key_inflates_nothing(ws, baselines):
    path = ws.write("bomb.npz", npz_bomb())
    assert path.stat().st_size < 400_000
    error, peak = attack(ws, "2: 390 KB .npz, --key names a missing member", matrix_args(path, "--key", "missing"))
    assert error == f"Error: {path}: no array named 'missing'; it holds: a, bomb"
    bounded(peak, baselines, "ingest matrix (.npz)")


def test_2_variant_asking_for_the_bomb_member_is_refused_by_its_ratio(ws, baselines):
    path = ws.write("bomb.npz", npz_bomb())
    error, peak = attack(ws, "2 variant: --key names the 1028:1 member", matrix_args(path, "--key", "bomb"))
    assert error.startswith(f"Error: {path}[bomb]: declares 400000128 bytes (381.5 MiB) from ")
    assert "above --max-ratio 1000 (a decompression bomb?)" in error
    bounded(peak, baselines, "ingest matrix (.npz)")


def test_2_variant_a_member_lying_about_its_size_is_stopped(ws, baselines):
    # the member declares 1000 bytes (its ratio looks harmless) but inflates to 400 MB: inflating
    # stops at the declared size, and those 1000 bytes fail the member's CRC
    path = ws.write("liar.npz", claim_size(npz_bomb(), "bomb.npy", 1000))
    error, peak = attack(ws, "2 variant: member declaring 1000 bytes, inflating to 400 MB",
                         matrix_args(path, "--key", "bomb"))
    assert error == f"Error: {path}[bomb]: not a readable .npy file (Bad CRC-32 for file 'bomb.npy')"
    bounded(peak, baselines, "ingest matrix (.npz)")


def descriptor_args(queries: Path, ws: Workspace) -> list:
    return ["ingest", "descriptors", "-d", "d", "-t", "t", "--queries", queries, "--refs",
            ws.write("r.npy", npy_bytes(SIM)), "--gt-tolerance", "0"]


def test_2_variant_mat_cell_array_declaring_900_million_elements(ws, baselines):
    # scipy's loadmat allocates a declared cell array before reading it: 7 GB for this 100-byte file
    path = ws.write("q.mat", mat_cell_bomb(30000, 30000))
    error, peak = attack(ws, "2 variant: 100-byte .mat declaring a 30000 x 30000 cell array",
                         descriptor_args(path, ws))
    assert error == f"Error: {path}: variable c is a cell array, not a numeric matrix"
    bounded(peak, baselines, "ingest descriptors (.mat)")


def test_2_variant_mat_compressed_variable_beyond_the_ratio(ws, baselines):
    path = ws.write("q.mat", mat_zeros_bomb(20000, 2000))  # 320 MB of zeros in ~310 KB
    error, peak = attack(ws, "2 variant: .mat with a 320 MB compressed variable of zeros",
                         descriptor_args(path, ws))
    assert error.startswith(f"Error: {path}: variable 1 inflates to more than ")
    assert error.endswith("above --max-ratio 1000 (a decompression bomb?)")
    bounded(peak, baselines, "ingest descriptors (.mat)")


def gt_args(ws: Workspace, gt: Path) -> list:
    return ["ingest", "matrix", ws.write("s.npy", npy_bytes(SIM)), "-d", "d", "-t", "t", "--gt", gt]


def test_2_variant_struct_gt_beside_a_declared_cell_array_reads_only_its_field(ws, baselines):
    # GT.names declares a 30000 x 30000 cell array: scipy allocates 7 GB when it loads the struct;
    # the field asked for (GThard, found by name) is loaded alone, so the ingest succeeds at a normal peak
    gt = ws.write("gt.mat", MAT_HEADER + struct_of(b"GT", {"GThard": logical_matrix(GT_QR.T),
                                                           "names": matrix(1, (30000, 30000), b"")}))
    proc, peak = run_measured(["--lake", ws.lake, *gt_args(ws, gt)], cwd=ws.root)
    assert proc.returncode == 0, proc.stderr
    REPORT.append({"attack": "2 extra: struct GT whose sibling field declares a 30000 x 30000 cell array (accepted)",
                   "error": "", "peak_mb": round(peak, 1)})
    bounded(peak, baselines, "ingest matrix --gt (.mat)")


def test_2_variant_struct_gt_with_a_compressed_bomb_field(ws, baselines):
    # VPR_Tutorial's layout (struct GT) whose compressed variable also holds 320 MB of zeros: refused
    # while the folder's files are listed, before any score matrix is read
    chunks = struct_chunks(b"GT", {"GThard": [logical_matrix(GT_QR.T)], "pad": zeros_matrix_chunks(20000, 2000)})
    folder = _tutorial_folder(ws, MAT_HEADER + deflated(chunks))
    error, peak = attack(ws, "2 variant: struct GT with a 320 MB compressed field (ingest tutorial)",
                         ["ingest", "tutorial", folder, "-d", "d"])
    assert error.startswith(f"Error: {folder / 'gt.mat'}: variable 1 inflates to more than ")
    assert error.endswith("above --max-ratio 1000 (a decompression bomb?)")
    bounded(peak, baselines, "ingest tutorial (.mat)")


def test_2_variant_sparse_gt_that_is_10_gb_once_dense(ws, baselines):
    import scipy.io
    import scipy.sparse

    gt = ws.inputs / "gt.mat"
    scipy.io.savemat(gt, {"GThard": scipy.sparse.csc_matrix((100000, 100000), dtype=bool)}, do_compression=True)
    error, peak = attack(ws, "2 variant: sparse 100000 x 100000 GT (10 GB once dense)", gt_args(ws, gt))
    assert error.startswith(f"Error: {gt}: sparse variable GThard is 100000 x 100000: 10000000000 bytes (9.3 GiB) "
                            "once dense, from ")
    assert error.endswith("above --max-ratio 1000")
    bounded(peak, baselines, "ingest matrix --gt (.mat)")


def test_2_variant_v73_dataset_declaring_10_gb_it_never_stored(ws, baselines):
    import h5py

    gt = save_v73(ws.inputs / "gt.mat", {})
    with h5py.File(gt, "a") as fh:
        fh.create_dataset("GThard", shape=(100000, 100000), dtype="u1").attrs["MATLAB_class"] = np.bytes_("logical")
    error, peak = attack(ws, "2 variant: v7.3 GT dataset of 100000 x 100000 never written", gt_args(ws, gt))
    assert error == (f"Error: {gt}: variable GThard is 100000 x 100000: 10000000000 bytes (9.3 GiB) from 0 stored "
                     "bytes, above --max-ratio 1000 (a decompression bomb?)")
    bounded(peak, baselines, "ingest matrix --gt (.mat)")


# --- 3. long-format CSV guessed as a wide matrix -----------------------------------------------------

LONG = "query_id,ref_id,similarity\n" + "".join(f"{q},{r},{0.1 * (q + r):.1f}\n" for q in range(4) for r in range(3))


def test_3_long_csv_with_a_duplicate_pair_names_it_and_its_line(ws):
    lines = LONG.splitlines(keepends=True)
    lines[6] = "1,1,0.9\n"  # data row 6 (line 7) repeats (1, 1) of line 6 instead of giving (1, 2)
    path = ws.write("long.csv", "".join(lines))
    outcome = ws.run(matrix_args(path))
    assert outcome.error == (f"Error: {path}: line 7: duplicate pair (query_id 1, ref_id 1), first given on line 6; "
                             "long-format scores hold every pair exactly once")
    REPORT.append({"attack": "3: long CSV, one duplicate pair", "error": outcome.error, "peak_mb": None})


def test_3_long_csv_is_recognised_only_by_its_header(ws):
    # the correct file pivots into the 4 x 3 matrix (BOM and spaces around names allowed)
    outcome = ws.run(matrix_args(ws.write("long.csv", "\ufeff query_id , Ref_ID ,similarity\n" + LONG.split("\n", 1)[1])))
    assert outcome.code == 0, outcome
    with Engine(ws.lake) as eng:
        got = eng.query("SELECT query_id, ref_id, similarity FROM scores WHERE dataset = 'd' ORDER BY ALL").rows()
    assert [(q, r, round(s, 4)) for q, r, s in got] == [(q, r, round(0.1 * (q + r), 4)) for q in range(4) for r in range(3)]


@pytest.mark.parametrize(("text", "expected"), [
    ("query_id,ref_id,score\n0,0,1\n", "header query_id,ref_id,score names query_id/ref_id but is not the long "
                                       "format's query_id,ref_id,similarity; expected that header, or one column per reference"),
    ("query_id,ref_id,similarity\n0,0,1\n0,1,1\n1,1,1\n", "long-format scores must hold every (query_id, ref_id) "
                                                          "pair of 2 x 2 exactly once, got 3 rows; missing (query_id 1, ref_id 0) first"),
    ("query_id,ref_id,similarity\n0,0.5,1\n", "line 2: ref_id 0.5 is not an integer id in 0..2147483647"),
], ids=["other-header", "missing-pair", "fractional-id"])
def test_3_variant_ambiguous_long_files_are_refused(ws, text, expected):
    path = ws.write("long.csv", text)
    assert ws.run(matrix_args(path)).error == f"Error: {path}: {expected}"


def test_3_variant_gt_pairs_csv_with_a_duplicate_pair(ws):
    scores = ws.write("ok.npy", npy_bytes(SIM))
    gt = ws.write("gt.csv", "query_id,ref_id\n0,0\n1,1\n2,3\n1,1\n")
    outcome = ws.run(["ingest", "matrix", scores, "-d", "d", "-t", "t", "--gt", gt])
    assert outcome.error == f"Error: {gt}: line 5: duplicate pair (query_id 1, ref_id 1), first given on line 3"
    gt2 = ws.write("gt2.csv", "q,r\n0,0\n")
    assert ws.run(["ingest", "matrix", scores, "-d", "d", "-t", "t", "--gt", gt2]).error == (
        f"Error: {gt2}: header q,r is not query_id,ref_id; expected exactly those two names (any order), "
        "or no header and two columns")


# --- 4. a byte-order mark turning the first row into a header --------------------------------------

def test_4_csv_with_a_bom_keeps_its_first_row(ws):
    outcome = ws.run(matrix_args(ws.write("bom.csv", b"\xef\xbb\xbf0.5,0.25\n0.75,1\n")))
    assert outcome.code == 0 and "2 queries x 2 refs" in outcome.stdout, outcome
    with Engine(ws.lake) as eng:
        got = eng.query("SELECT query_id, ref_id, similarity FROM scores WHERE dataset = 'd' ORDER BY ALL").rows()
    assert got == [(0, 0, 0.5), (0, 1, 0.25), (1, 0, 0.75), (1, 1, 1.0)]
    REPORT.append({"attack": "4: 2 x 2 CSV starting with a UTF-8 BOM (now read as 2 x 2)", "error": "", "peak_mb": None})


@pytest.mark.parametrize(("raw", "expected"), [
    (b"\xef\xbb\xbfr0,0.5\n1,2\n", "line 1 (r0, 0.5) mixes names and numbers; expected a header of column names "
                                   "or a first row of numbers"),
    ("0.5,0.25\n".encode("utf-16"), "is UTF-16 text; save it as UTF-8 CSV"),
    (b",r0,r1\n0,0.5,0.25\n", "line 1 is a header with an empty column name (column 1); expected one name per "
                              "column (a pandas index column? save with index=False)"),
], ids=["bom-mixed-row", "utf16", "index-column"])
def test_4_variant_ambiguous_first_rows_are_refused(ws, raw, expected):
    path = ws.write("s.csv", raw)
    outcome = ws.run(matrix_args(path))
    assert outcome.error == f"Error: {path}: {expected}"
    REPORT.append({"attack": f"4 variant: {raw[:12]!r}...", "error": outcome.error, "peak_mb": None})


# --- 5. vpr fetch of a zip bomb --------------------------------------------------------------------

def _unpacked(ws: Workspace) -> list[Path]:
    return [p for p in ws.dest.rglob("*") if p.is_file() and ".downloads" not in p.parts]


def test_5_fetch_zip_bomb_is_refused_before_writing(ws, baselines):
    archive = zip_bomb()
    assert len(archive) < 110_000
    registry = fetch_registry(ws, archive, ".zip")
    error, peak = attack(ws, "5: fetch of a 100 KB zip unpacking to 101 MB",
                         ["fetch", "fz", "--dest", ws.dest, "-q", "--registry", registry], lake=False)
    download = ws.dest / ".downloads" / "fz-ds.zip"
    assert error.startswith(f"Error: {download}: member 'ds/refs/big.bin': declares 105906176 bytes (101.0 MiB) from ")
    assert "above --max-ratio 1000 (a decompression bomb?)" in error
    assert _unpacked(ws) == []
    bounded(peak, baselines, "fetch")


def test_5_variant_tar_gz_bomb_is_stopped_while_decompressing(ws, baselines):
    archive = tar_bomb()
    registry = fetch_registry(ws, archive, ".tar.gz")
    error, peak = attack(ws, "5 variant: fetch of a 200 KB tar.gz unpacking to 200 MB",
                         ["fetch", "fz", "--dest", ws.dest, "-q", "--registry", registry], lake=False)
    download = ws.dest / ".downloads" / "fz-ds.tar.gz"
    assert error == (f"Error: {download}: decompresses to more than {1000 * len(archive)} bytes "
                     f"({1000 * len(archive) / 2**20:.1f} MiB), --max-ratio times the archive's size "
                     "(a decompression bomb?); nothing was unpacked")
    assert _unpacked(ws) == []
    bounded(peak, baselines, "fetch")


def test_5_variant_declared_size_and_max_bytes_bound_the_total(ws, baselines):
    # truthful, modestly compressed members: bounded by the registry's declared size, or by --max-bytes
    buf = io.BytesIO()
    rng = np.random.default_rng(5)
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("ds/queries/1.png", rng.bytes(3000))
        zf.writestr("ds/refs/1.png", rng.bytes(3000))
    registry = fetch_registry(ws, buf.getvalue(), ".zip", unpacked_bytes=5000)
    error, _ = attack(ws, "5 variant: registry declares unpacked_bytes = 5000 for 6000 bytes",
                      ["fetch", "fz", "--dest", ws.dest, "-q", "--registry", registry], lake=False)
    assert error == (f"Error: {ws.dest / '.downloads' / 'fz-ds.zip'}: members declare 6000 bytes (5.9 KiB) in all, "
                     "more than --max-bytes allows (5000 bytes (4.9 KiB)); nothing was unpacked")
    registry = fetch_registry(ws, buf.getvalue(), ".zip")
    error, _ = attack(ws, "5 variant: --max-bytes 5K", ["fetch", "fz", "--dest", ws.dest, "-q", "--registry",
                                                         registry, "--max-bytes", "5K"], lake=False)
    assert "more than --max-bytes allows (5120 bytes" in error
    assert _unpacked(ws) == []


def test_5_variant_zip_member_lying_about_its_size(ws, baselines):
    # declares 1000 bytes, inflates to 101 MB: writing stops at 1000 bytes, then the CRC fails
    registry = fetch_registry(ws, claim_size(zip_bomb(), "ds/refs/big.bin", 1000), ".zip")
    error, peak = attack(ws, "5 variant: zip member declaring 1000 bytes, inflating to 101 MB",
                         ["fetch", "fz", "--dest", ws.dest, "-q", "--registry", registry], lake=False)
    assert error.startswith(f"Error: {ws.dest / '.downloads' / 'fz-ds.zip'}: corrupt archive (BadZipFile: Bad CRC-32")
    assert _unpacked(ws) == []
    bounded(peak, baselines, "fetch")


# --- 6. registry paths escaping --dest ----------------------------------------------------------------

@pytest.mark.parametrize("folder", ["../../../elsewhere", "/tmp/vpr-escaped-abs", "ds/../../up", "C:\\x"],
                         ids=["dotdot", "absolute", "inner-dotdot", "drive"])
def test_6_registry_folders_cannot_leave_dest(ws, folder):
    registry = ws.write("registry.toml", fetch_registry(ws, _valid_zip(), ".zip").read_text().replace(
        'folders = ["ds"]', f"folders = [{json.dumps(folder)}]"))
    shown = folder
    for args in (["fetch", "fz", "--dest", ws.dest, "-q", "--registry", registry],
                 ["ingest", "images", "-d", "fz", "--data-dir", ws.dest, "--registry", registry, "-q"]):
        outcome = ws.run(args)
        assert outcome.error == (f"Error: {registry}: datasets.fz.folders: {shown!r} is not a relative path inside "
                                 "--dest / --data-dir (absolute paths and .. are refused)")
    assert not Path("/tmp/vpr-escaped-abs").exists() and not (ws.root.parents[1] / "elsewhere").exists()
    assert not ws.dest.exists()
    REPORT.append({"attack": f"6: registry folders = [{folder!r}]", "error": outcome.error, "peak_mb": None})


def test_6_variant_glob_and_gt_file_are_confined_too(ws):
    base = fetch_registry(ws, _valid_zip(), ".zip").read_text()
    registry = ws.write("r2.toml", base.replace('folders = ["ds"]', 'folders = ["ds"]\nglob = "../../*.png"'))
    assert ws.run(["registry", "--registry", registry]).error == (
        f"Error: {registry}: datasets.fz.glob: '../../*.png' is not a relative path inside the image folder "
        "(absolute paths and .. are refused)")
    registry = ws.write("r3.toml", base.replace('gt = { rule = "tolerance", n = 1 }',
                                                'gt = { rule = "file", file = "/etc/passwd" }'))
    assert ws.run(["registry", "--registry", registry]).error == (
        f"Error: {registry}: datasets.fz.gt.file: must be a folder name inside the dataset folder, got '/etc/passwd'")


# --- 7. names whose slugs collide ---------------------------------------------------------------------

def test_7_dataset_names_with_one_slug_do_not_merge(ws):
    ok = ws.write("ok.npy", npy_bytes(SIM))
    assert ws.run(["ingest", "matrix", ok, "-d", "café", "-t", "t", "--gt-tolerance", "0"]).code == 0
    outcome = ws.run(["ingest", "matrix", ok, "-d", "caf_", "-t", "u", "--gt-tolerance", "0"])
    assert outcome.error == (f"Error: dataset name 'caf_' gives the id caf_, which lake {ws.lake} holds for dataset "
                             "'café'; give that name to add to it, pass --replace to replace it, or choose another name")
    REPORT.append({"attack": "7: -d café then -d caf_", "error": outcome.error, "peak_mb": None})
    # --replace takes the id over: the dataset is replaced, not merged, and `vpr datasets` shows the new name
    assert ws.run(["ingest", "matrix", ok, "-d", "caf_", "-t", "u", "--gt-tolerance", "0", "--replace"]).code == 0
    listed = ws.run(["datasets", "--format", "csv"]).stdout.splitlines()
    assert listed[0].startswith("dataset,name,") and any(line.startswith("caf_,caf_,3,4,") and ",u," in line
                                                         for line in listed)


def test_7_variant_technique_name_over_another_files_technique(ws):
    ok = ws.write("ok.npy", npy_bytes(SIM))
    other = ws.write("other.npy", npy_bytes(SIM[:, ::-1].copy()))
    assert ws.run(["ingest", "matrix", ok, "-d", "d", "-t", "net_vlad", "--gt-tolerance", "0"]).code == 0
    outcome = ws.run(["ingest", "matrix", other, "-d", "d", "-t", "Net VLAD", "--gt-tolerance", "0"])
    assert outcome.error == ("Error: technique name 'Net VLAD' gives the id net_vlad, which dataset d holds for "
                             "technique 'net_vlad'; pass --replace to replace it, or choose another name")
    REPORT.append({"attack": "7 variant: -t 'Net VLAD' over net_vlad", "error": outcome.error, "peak_mb": None})
    # re-ingesting under the same name still replaces; the image front end checks too, before describing
    assert ws.run(["ingest", "matrix", other, "-d", "d", "-t", "net_vlad", "--gt-tolerance", "0"]).code == 0
    images = ws.run(["ingest", "images", "-d", "gardens", "--data-dir", gardens(ws), "-t", "sad", "--into", "D", "-q"])
    assert images.error == (f"Error: dataset name 'D' gives the id d, which lake {ws.lake} holds for dataset 'd'; "
                            "give that name to add to it, pass --replace to replace it, or choose another name")


def test_7_variant_two_names_with_one_slug_in_one_ingest(ws):
    tree = ws.inputs / "tree"
    vprbench_tree(tree)
    shutil.copytree(tree / "precomputed_matches" / "ds" / "tech", tree / "precomputed_matches" / "ds" / "Tech")
    outcome = ws.run(["ingest", "vprbench", tree, "-d", "ds"])
    assert outcome.error is not None and "give the same technique id tech" in outcome.error
    from vpr_analytics.errors import VprError
    from vpr_analytics.ingest.core import technique_ids

    with pytest.raises(VprError, match="technique names 'Net VLAD' and 'net_vlad' both give the id net_vlad"):
        technique_ids(["Net VLAD", "net_vlad"])


# --- 8. images whose header asks for gigapixels -------------------------------------------------------

def images_args(data: Path, *extra: str) -> list:
    return ["ingest", "images", "-d", "gardens", "--data-dir", data, "-t", "sad", "-q", *extra]


@pytest.mark.parametrize(("name", "width", "height", "rows"), [
    ("8: PNG header claiming 100000 x 100000", 100000, 100000, 10),
    ("8 variant: truncated 16000 x 16000 PNG", 16000, 16000, 500),
    ("8 variant: real 12000 x 12000 PNG (420 KB)", 12000, 12000, None),
], ids=["header-100000", "truncated-16000", "real-12000"])
def test_8_images_over_max_pixels_are_refused_from_their_header(ws, baselines, name, width, height, rows):
    data = gardens(ws, png(width, height, rows))
    bad = data / "GardensPoint" / "night_right" / "Image001.png"
    error, peak = attack(ws, name, images_args(data))
    assert error == f"Error: {bad}: {width} x {height} = {width * height} pixels exceeds --max-pixels (50000000)"
    bounded(peak, baselines, "ingest images")


def test_8_variant_decoder_failures_are_one_line_without_library_noise(ws, baselines):
    # a truncated 200 x 300 PNG: libpng prints "libpng error: ..." on stderr; that text is the
    # reason in the one Error line, and nothing else reaches stderr
    import cv2

    ok, encoded = cv2.imencode(".png", np.random.default_rng(1).integers(0, 256, (200, 300, 3), dtype=np.uint8))
    raw = encoded.tobytes()
    data = gardens(ws, raw[: len(raw) // 2])
    bad = data / "GardensPoint" / "night_right" / "Image001.png"
    error, peak = attack(ws, "8 variant: truncated 300 x 200 PNG (decoder failure)", images_args(data))
    assert error.startswith(f"Error: {bad}: not a readable image (libpng error: ")
    bounded(peak, baselines, "ingest images")
    data = gardens(ws, b"\xff\xd8\xff\xe0\x00\x10JFIF truncated")
    error, _ = attack(ws, "8 variant: JPEG without a frame header", images_args(data))
    assert error == f"Error: {bad}: not a readable image (a JPEG that ends before its frame header)"


def test_8_variant_max_pixels_is_the_limit(ws):
    data = gardens(ws)
    frame = data / "GardensPoint" / "night_right" / "Image000.png"  # queries are checked first
    outcome = ws.run(images_args(data, "--max-pixels", "3000"))
    assert outcome.error == f"Error: {frame}: 64 x 48 = 3072 pixels exceeds --max-pixels (3000)"
    assert ws.run(images_args(data, "--max-pixels", "3072")).code == 0
