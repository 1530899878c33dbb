"""Hostile input (issue 11 item 4): every parser of user input, fuzzed with hypothesis.

Each malformed file goes through the real CLI (`vpr ...` on the click group, in-process)
and must end in a one-line `Error: ...` with exit status 1: never an internal error (an
exception other than VprError), never a traceback, the lake byte-for-byte unchanged,
nothing new outside the lake (or the fetch destination), and no marker file created by a
pickle payload. Inputs that happen to be valid must leave a lake `vpr lake check` passes.
A smaller sample runs through `main()` in a memory-capped subprocess with a timeout, which
proves the same without the test harness: stderr is exactly one `Error:` line, no hang.

Parsers: safe_pickle (.npy/.npz, object arrays), readers (score matrices .npy/.npz/.csv/
.parquet, GT .npy/.npz/.csv, descriptors .npy/.npz/.mat), the VPR-Bench tree, SwitchFuse
units TOML, the dataset registry TOML, fetched archives, data_schema TOML and .sql files;
plus dataset/technique names, which are slugged or refused and never reach SQL text.
"""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
import pytest
from conftest import build_lake
from fuzz_helpers import (
    FORMS,
    HOSTILE_NAMES,
    LINK_TARGETS,
    SAFE_NAMES,
    Member,
    Outcome,
    array_pickle,
    assert_clean_error,
    assert_main_failed_cleanly,
    calls,
    csv_bytes,
    evil_call,
    hostile_pickles,
    invoke,
    listing,
    mat_bytes,
    mutated,
    npy_bytes,
    npy_with_header,
    npz_bytes,
    object_npy,
    parquet_bytes,
    pickle_is_live,
    run_main,
    tar_bytes,
    text_mutated,
    toml_document,
    toml_value,
    toml_values,
    vprbench_gt,
    vprbench_precomputed,
    wrap_in_array,
    zip_bytes,
    zip_with_claimed_size,
)
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context
from test_lake import snapshot

from vpr_analytics.errors import VprError
from vpr_analytics.ingest.ground_truth import GroundTruth
from vpr_analytics.lake import Lake
from vpr_analytics.lake_check import check_lake

FUZZ = settings(deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                                      HealthCheck.data_too_large])


def fuzz(n: int) -> settings:
    """`n` examples per run, no deadline (subprocess runs carry their own timeout)."""
    return settings(FUZZ, max_examples=n)
RNG = np.random.default_rng(11)
SIM = RNG.random((3, 4))  # the valid score matrix most mutations start from: 3 queries x 4 refs


class Workspace:
    """A folder with `in/` (the fuzzed files), `lake/` and `dest/`; every run is checked."""

    def __init__(self, root: Path, *, base_lake: bool = False):
        self.root = root
        self.inputs = root / "in"
        self.lake = root / "lake"
        self.dest = root / "dest"
        self.marker = root / "in" / "MARKER"
        self.inputs.mkdir(parents=True, exist_ok=True)
        if base_lake and not self.lake.exists():
            build_lake(self.lake, "base", {"a": SIM, "b": SIM[:, ::-1].copy(), "c": SIM ** 2}, [[0], [1, 2], [3]])
        self.valid = 0

    def write(self, name: str, data: bytes | str) -> Path:
        path = self.inputs / name
        path.write_bytes(data.encode("utf-8", "surrogatepass") if isinstance(data, str) else data)
        return path

    def run(self, args: list, *, lake: bool = True) -> Outcome:
        """`vpr [--lake LAKE] ARGS`, checked: clean error + untouched lake, or success + sound lake."""
        lake_before = snapshot(self.lake) if self.lake.exists() else {}
        skip = (self.lake, self.dest)
        outside_before = listing(self.root.parents[3], skip=skip)
        outcome = invoke(["--lake", self.lake, *args] if lake else args)
        assert listing(self.root.parents[3], skip=skip) == outside_before, "a file was written outside the lake"
        assert not self.marker.exists(), "a pickle payload ran"
        if currently_in_test_context():  # outcome counts in --hypothesis-show-statistics
            event("valid input: exit 0" if outcome.code == 0 else "clean Error: exit 1")
        if outcome.code == 0:
            self.valid += 1
            if self.lake.exists():
                assert check_lake(Lake(self.lake)) == []
        else:
            assert_clean_error(outcome)
            after = snapshot(self.lake) if self.lake.exists() else {}
            assert after == lake_before, "a failed command changed the lake"
        return outcome


@pytest.fixture
def ws(tmp_path):
    return Workspace(tmp_path / "a" / "b" / "c" / "ws")


@pytest.fixture
def ws_base(tmp_path):
    return Workspace(tmp_path / "a" / "b" / "c" / "ws", base_lake=True)


def ingest_matrix(ws: Workspace, scores: Path, *gt: str) -> Outcome:
    return ws.run(["ingest", "matrix", scores, "-d", "fz", "-t", "t", *(gt or ("--gt-tolerance", "0"))])


# --- .npy / .npz: safe_pickle and the matrix readers -----------------------------------------

VALID_ARRAYS = [SIM, SIM.astype(np.float32), (SIM * 100).astype(np.int16), SIM > 0.5,
                np.array([[1, 2.5], [3, 4]], dtype=object), np.array([["a", "b"]]), SIM.astype(np.complex64),
                np.zeros((2, 2), dtype=[("a", "<f4"), ("b", "<i2")]), np.arange(4).astype("<m8[s]").reshape(2, 2),
                np.arange(4).astype("<M8[D]").reshape(2, 2)]


@fuzz(150)
@given(data=st.data())
def test_npy_mutations(ws, data):
    base = data.draw(st.sampled_from(VALID_ARRAYS), label="array")
    raw = data.draw(mutated(npy_bytes(base)) | st.binary(max_size=200), label="bytes")
    ingest_matrix(ws, ws.write("s.npy", raw))


@fuzz(60)
@given(data=st.data())
def test_npz_mutations(ws, data):
    arrays = data.draw(st.sampled_from([{"s": SIM}, {"a": SIM, "b": SIM}, {"o": np.array([[1, 2]], dtype=object)}]))
    raw = data.draw(mutated(npz_bytes(arrays)), label="bytes")
    ingest_matrix(ws, ws.write("s.npz", raw))


@fuzz(40)
@given(names=st.lists(st.text(min_size=1, max_size=10) | st.sampled_from(["a\nb.npy", "../x.npy", "/abs.npy", "x\x00y"]),
                      min_size=1, max_size=3),
       key=st.none() | st.text(max_size=5))
def test_npz_member_names(ws, names, key):
    import io
    import warnings
    import zipfile

    fh = io.BytesIO()
    with zipfile.ZipFile(fh, "w") as zf, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # duplicate names are part of the fuzz
        for i, name in enumerate(names):
            zf.writestr(name, npy_bytes(SIM) if i == 0 else object_npy(b"cos\nsystem\n(Vtrue\ntR."))
    ingest_matrix(ws, ws.write("s.npz", fh.getvalue()), "--gt-tolerance", "0", *(["--key", key] if key else []))


# header shapes whose data would take 8 GB .. far beyond memory; the file holds 64 bytes
huge_shapes = st.lists(st.integers(1, 2**40), min_size=1, max_size=3).filter(lambda s: np.prod(s, dtype=object) > 2**30)
dtypes = st.sampled_from(["<f8", "<f4", "|u1", "<i8", "<c16", "<U10", "|S3", "|b1", "|V8", "<m8[s]",
                          [("a", "<f8"), ("b", "<i4")], "|O"])


@fuzz(60)
@given(shape=huge_shapes | st.lists(st.integers(-3, 4), max_size=3), descr=dtypes, fortran=st.booleans(),
       as_npz=st.booleans())
def test_npy_header_shapes_and_dtypes_fail_fast(ws, shape, descr, fortran, as_npz):
    # a header claiming terabytes must be refused from the header: no allocation is attempted
    # (numpy itself would raise MemoryError, or allocate and then find the data short)
    raw = npy_with_header({"descr": descr, "fortran_order": fortran, "shape": tuple(shape)}, b"\x00" * 64)
    path = ws.write("s.npz", _npz_member("s.npy", raw)) if as_npz else ws.write("s.npy", raw)
    ingest_matrix(ws, path)


def _npz_member(name: str, raw: bytes) -> bytes:
    import io
    import zipfile

    fh = io.BytesIO()
    with zipfile.ZipFile(fh, "w") as zf:
        zf.writestr(name, raw)
    return fh.getvalue()


@fuzz(150)
@given(data=st.data())
def test_hostile_pickles_never_run(ws, data):
    payload = data.draw(hostile_pickles(ws.marker), label="pickle")
    shape = data.draw(st.sampled_from([(1,), (1, 1), (6,), (2, 2)]), label="shape")
    where = data.draw(st.sampled_from(["scores.npy", "scores.npz", "gt.npy", "descriptors.npy"]), label="where")
    raw = object_npy(payload, shape)
    if where == "scores.npy":
        ingest_matrix(ws, ws.write("s.npy", raw))
    elif where == "scores.npz":
        ingest_matrix(ws, ws.write("s.npz", _npz_member("s.npy", raw)))
    elif where == "gt.npy":
        ingest_matrix(ws, ws.write("ok.npy", npy_bytes(SIM)), "--gt", ws.write("gt.npy", raw))
    else:
        ws.run(["ingest", "descriptors", "-d", "fz", "-t", "t", "--queries", ws.write("q.npy", raw),
                "--refs", ws.write("r.npy", npy_bytes(SIM)), "--gt-tolerance", "0"])


def test_pickle_payloads_are_live(tmp_path):
    # the standard unpickler really runs the payloads the fuzz uses: otherwise refusing them proves nothing
    marker = tmp_path / "MARKER"
    for module, name, args in calls(marker)[:12]:
        if module in ("numpy",):  # refused either way; their call signatures do not matter here
            continue
        for form in ("reduce", "stack_global", "inst", "obj", "build"):
            for how in ("bare", "list", "array"):
                assert pickle_is_live(wrap_in_array(evil_call(module, name, args, form), how), marker), \
                    (module, name, form, how)
    assert set(FORMS) >= {"reduce", "inst", "obj", "newobj", "build"}


object_elements = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats() | st.complex_numbers()
    | st.text(max_size=5) | st.binary(max_size=5) | st.sampled_from([10**400, -(10**400), float("nan")]),
    lambda inner: st.lists(inner, max_size=3) | st.tuples(inner, inner) | st.frozensets(st.integers(), max_size=2)
    | st.dictionaries(st.text(max_size=3), inner, max_size=2) | st.lists(inner, max_size=3).map(
        lambda xs: np.array(xs + [None], dtype=object)[:-1]),
    max_leaves=8)


def _object_array(elements: list, shape: tuple[int, ...]) -> np.ndarray:
    out = np.empty(shape, dtype=object)
    flat = out.reshape(-1)
    for i in range(flat.size):
        flat[i] = elements[i % len(elements)]
    return out


@fuzz(80)
@given(elements=st.lists(object_elements, min_size=1, max_size=6),
       shape=st.sampled_from([(2, 2), (3, 4), (1, 2), (6,), (3, 2)]),
       role=st.sampled_from(["scores", "gt", "vprbench_matches", "vprbench_gt"]))
def test_object_arrays_with_odd_elements(ws, elements, shape, role):
    # legitimate pickles (numpy's own) of object arrays holding anything plain Python can hold
    arr = _object_array(elements, shape)
    raw = npy_bytes(arr)
    if role == "scores":
        ingest_matrix(ws, ws.write("s.npy", raw))
    elif role == "gt":
        ingest_matrix(ws, ws.write("ok.npy", npy_bytes(SIM)), "--gt", ws.write("gt.npy", raw))
    else:
        tree = _vprbench_tree(ws, matches=raw if role == "vprbench_matches" else None,
                              gt=raw if role == "vprbench_gt" else None)
        ws.run(["ingest", "vprbench", tree, "-d", "ds"])


def test_self_referencing_and_deep_object_arrays(ws):
    # a list containing itself (memo GET), and a list nested 100000 deep (no recursion to build it)
    n = 100_000
    elements = {"loop": b"(lp0\ng0\na", "deep": b"]" * n + b"a" * (n - 1)}
    for core in elements.values():
        assert ingest_matrix(ws, ws.write("s.npy", object_npy(array_pickle(core, (2, 2)), (2, 2)))).code == 1
        gt = object_npy(array_pickle(core, (3, 2), fill=0), (3, 2))
        assert ingest_matrix(ws, ws.write("ok.npy", npy_bytes(SIM)), "--gt", ws.write("gt.npy", gt)).code == 1
        matches = object_npy(array_pickle(core, (6,)), (6,))
        assert ws.run(["ingest", "vprbench", _vprbench_tree(ws, matches=matches), "-d", "ds"]).code == 1
        assert ws.run(["ingest", "vprbench", _vprbench_tree(ws, gt=gt), "-d", "ds"]).code == 1


@pytest.mark.parametrize("payload", [
    b"cbuiltins\nbytearray\n(J\x00\x00\x00\x7ftR.",  # bytearray(2**31): a 2 GB zero-filled buffer
    b"cbuiltins\nbytes\n(\x8a\x09" + b"\x00" * 8 + b"\x01tR.",  # bytes(2**64)
    b"cnumpy\nndarray\n((J\x00\x00\x01\x00J\x00\x00\x01\x00ttR.",  # an uninitialised 65536 x 65536 array
    b"cnumpy.core.multiarray\n_reconstruct\n(cnumpy\nndarray\n(J\x00\x00\x01\x00J\x00\x00\x01\x00tVb\ntR.",
], ids=["bytearray", "bytes", "ndarray-call", "reconstruct-shape"])
def test_pickles_cannot_allocate_large_buffers(ws, payload):
    # the allowed constructors, asked for gigabytes: refused before allocating
    assert ingest_matrix(ws, ws.write("s.npy", object_npy(payload, (65536, 65536)))).code == 1


# --- CSV and Parquet score matrices -----------------------------------------------------------

csv_cells = st.sampled_from(["0.5", "1", "-2", "1e3", "nan", "NaN", "inf", "-inf", "1e999", "9" * 400, "", " ",
                             "abc", '"', '"1"', "\x00", "１", "1_000", "0x10", "1,5", "\ufeff1", "1e", "--1", "\t"])


@st.composite
def csv_texts(draw: st.DrawFn) -> bytes:
    sep = draw(st.sampled_from([",", ";", "\t", " ", ", "]))
    rows = draw(st.lists(st.lists(csv_cells, min_size=0, max_size=5), min_size=0, max_size=5))
    header = draw(st.sampled_from([None, "a,b,c", "query_id,ref_id", "x y", '"' + "h" * 140000]))
    eol = draw(st.sampled_from(["\n", "\r\n", "\r"]))
    lines = ([header] if header else []) + [sep.join(r) for r in rows]
    raw = eol.join(lines).encode("utf-8", "surrogatepass")
    return raw + draw(st.sampled_from([b"", b"\n", b"\xff\xfe", b"\x80abc\n"]))


@fuzz(120)
@given(raw=csv_texts() | mutated(csv_bytes(SIM)) | mutated(csv_bytes(SIM, ";", header=True)) | st.binary(max_size=100))
def test_csv_matrices(ws, raw):
    ingest_matrix(ws, ws.write("s.csv", raw))


def _parquet_variants() -> list[bytes]:
    wide = pa.table({f"r{j}": SIM[:, j] for j in range(4)})
    q, r = np.divmod(np.arange(12), 4)
    long = pa.table({"query_id": q, "ref_id": r, "similarity": SIM.reshape(-1)})
    return [parquet_bytes(wide), parquet_bytes(long)]


odd_columns = st.sampled_from([
    pa.array([0, 1, 2]), pa.array([2**63 - 1, 0, 1], pa.int64()), pa.array([2**64 - 1, 0, 1], pa.uint64()),
    pa.array([-1, 0, 1]), pa.array([0.5, None, 1.0]), pa.array(["a", "b", "c"]), pa.array(["1", "2", "3"]),
    pa.array([[1.0], [2.0], [3.0]]), pa.array([True, False, True]), pa.array([None, None, None], pa.int32()),
    pa.array([b"x", b"y", b"z"]), pa.array([1, 2, 3], pa.int8()).dictionary_encode(),
    pa.array([{"x": 1}, {"x": 2}, {"x": 3}]), pa.array([0, 0, 0]), pa.array([float("nan"), 1e308, -1e308]),
])


@fuzz(80)
@given(data=st.data())
def test_parquet_matrices(ws, data):
    kind = data.draw(st.sampled_from(["mutated", "columns"]))
    if kind == "mutated":
        raw = data.draw(mutated(data.draw(st.sampled_from(_parquet_variants()))))
    else:
        names = data.draw(st.lists(st.sampled_from(["query_id", "ref_id", "similarity", "r0", "x", "x", ""]),
                                   min_size=1, max_size=4))
        cols = [data.draw(odd_columns) for _ in names]
        raw = parquet_bytes(pa.Table.from_arrays(cols, names=names))
    ingest_matrix(ws, ws.write("s.parquet", raw))


# --- ground truth files -----------------------------------------------------------------------

gt_ids = st.integers(-3, 6) | st.sampled_from([1.5, float("nan"), float("inf"), 1e300, 2**70, -(2**63), True])


@fuzz(80)
@given(data=st.data())
def test_ground_truth_files(ws, data):
    kind = data.draw(st.sampled_from(["pairs_csv", "bool_npy", "bool_npz", "vprbench_npy"]))
    scores = ws.write("ok.npy", npy_bytes(SIM))
    if kind == "pairs_csv":
        header = data.draw(st.sampled_from(["", "query_id,ref_id\n", "ref_id,query_id\n", "q,r\n", "query_id\n"]))
        rows = data.draw(st.lists(st.tuples(gt_ids, gt_ids), max_size=6))
        body = "".join(f"{q},{r}\n" for q, r in rows)
        path = ws.write("gt.csv", data.draw(st.just((header + body).encode()) | mutated((header + body).encode())))
    elif kind in ("bool_npy", "bool_npz"):
        shape = data.draw(st.sampled_from([(3, 4), (4, 3), (3, 3), (12,), (3, 4, 1), (0, 4)]))
        dtype = data.draw(st.sampled_from([bool, np.int8, np.float64, np.uint8, np.complex64, "<U1"]))
        values = data.draw(st.lists(st.sampled_from([0, 1, 2, -1, 0.5, float("nan")]), min_size=1, max_size=4))
        with np.errstate(invalid="ignore"):  # nan as an integer: whatever the cast gives is fine
            arr = np.resize(np.asarray(values, dtype=np.float64), shape).astype(dtype) if np.prod(shape) else \
                np.zeros(shape, dtype=dtype)
        path = (ws.write("gt.npy", npy_bytes(arr)) if kind == "bool_npy"
                else ws.write("gt.npz", npz_bytes({data.draw(st.sampled_from(["GThard", "gt", "x"])): arr})))
    else:
        lists = data.draw(st.lists(st.lists(gt_ids, max_size=3), min_size=1, max_size=4))
        gt = np.empty((len(lists), 2), dtype=object)
        for i, refs in enumerate(lists):
            gt[i, 0], gt[i, 1] = data.draw(gt_ids), refs
        path = ws.write("gt.npy", npy_bytes(gt))
    ingest_matrix(ws, scores, "--gt", path, "--gt-layout", data.draw(st.sampled_from(["qr", "rq"])))


# --- descriptors (.npy/.npz/.mat) -------------------------------------------------------------

def _mat_variants() -> list[bytes]:
    return [mat_bytes({"d": SIM}), mat_bytes({"d": SIM}, compress=True), mat_bytes({"d": SIM, "e": SIM}),
            mat_bytes({"c": np.array([[SIM, "x"]], dtype=object)}, compress=True)]


@fuzz(80)
@given(data=st.data())
def test_descriptor_files(ws, data):
    suffix = data.draw(st.sampled_from([".mat", ".mat", ".npy", ".npz"]))
    if suffix == ".mat":
        raw = data.draw(mutated(data.draw(st.sampled_from(_mat_variants()))) | st.binary(max_size=300))
    elif suffix == ".npy":
        raw = data.draw(mutated(npy_bytes(SIM)))
    else:
        raw = data.draw(mutated(npz_bytes({"d": SIM})))
    ws.run(["ingest", "descriptors", "-d", "fz", "-t", "t", "--queries", ws.write("q" + suffix, raw),
            "--refs", ws.write("r.npy", npy_bytes(SIM)), "--gt-tolerance", "0"])


# --- the VPR-Bench tree -----------------------------------------------------------------------

def _vprbench_tree(ws: Workspace, *, matches: bytes | None = None, gt: bytes | None = None,
                   dataset_folder: str = "ds", technique_folders: tuple[str, ...] = ("tech",),
                   extra_folders: tuple[str, ...] = ()) -> Path:
    import shutil

    root = ws.inputs / "tree"
    shutil.rmtree(root, ignore_errors=True)
    gt_dir = root / "datasets" / dataset_folder
    gt_dir.mkdir(parents=True)
    (gt_dir / "ground_truth_new.npy").write_bytes(gt if gt is not None else npy_bytes(vprbench_gt([[0], [1, 2], [3]])))
    for name in technique_folders:
        folder = root / "precomputed_matches" / dataset_folder / name
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "precomputed_data_corrected.npy").write_bytes(
            matches if matches is not None else npy_bytes(vprbench_precomputed(SIM)))
    for name in extra_folders:
        (root / "precomputed_matches" / name).mkdir(parents=True, exist_ok=True)
        (root / "datasets" / name).mkdir(parents=True, exist_ok=True)
    return root


folder_names = st.sampled_from(["ds", "DS", "d s", "_", "-", "..", "...", "é", "a;b", "x'y", "tech", "--help", "a\nb"]) \
    | st.text(st.characters(blacklist_characters="/\x00", blacklist_categories=("Cs",)), min_size=1, max_size=12)


@fuzz(60)
@given(data=st.data())
def test_vprbench_trees(ws, data):
    kind = data.draw(st.sampled_from(["matches", "gt", "folders"]))
    if kind == "matches":
        tree = _vprbench_tree(ws, matches=data.draw(mutated(npy_bytes(vprbench_precomputed(SIM)))))
    elif kind == "gt":
        tree = _vprbench_tree(ws, gt=data.draw(mutated(npy_bytes(vprbench_gt([[0], [1, 2], [3]])))))
    else:
        techs = tuple(data.draw(st.lists(folder_names.filter(lambda n: n not in (".", "..")), min_size=1,
                                         max_size=3, unique=True)))
        extra = tuple(data.draw(st.lists(folder_names.filter(lambda n: n not in (".", "..", "ds")), max_size=2,
                                         unique=True)))
        tree = _vprbench_tree(ws, technique_folders=techs, extra_folders=extra)
    dataset = data.draw(st.sampled_from(["ds", "DS"]) | folder_names)
    technique = data.draw(st.none() | folder_names)
    ws.run(["ingest", "vprbench", tree, "-d", dataset, *(["-t", technique] if technique else [])])



def test_vprbench_folders_without_an_id_are_skipped(ws):
    # folders named `_` or `...` beside the dataset (or as a technique) cannot be ids: they are
    # skipped, not allowed to fail the ingest of the folders that can
    tree = _vprbench_tree(ws, technique_folders=("tech", "___"), extra_folders=("_", "...", "-"))
    outcome = ws.run(["ingest", "vprbench", tree, "-d", "ds"])
    assert outcome.code == 0 and "1 technique(s): tech" in outcome.stdout


# --- TOML: SwitchFuse units, the dataset registry, data_schema --------------------------------

VALID_UNITS = '[units]\nseasonal = ["a", "b"]\nillumination = ["c", "a"]\n'
VALID_REGISTRY = ('[datasets.fz]\ntitle = "Fuzz"\nqueries = "queries"\nrefs = "refs"\ngt = { rule = "tolerance", n = 1 }\n'
                  'sources = [{ url = "file:///nowhere.zip", kind = "archive" }]\n\n[datasets.fz2]\nextends = "fz"\n'
                  'title = "Fuzz 2"\n')
DEEP = ["a = " + "[" * 3000 + "]" * 3000, "a = " + "{b = " * 1500 + "1" + "}" * 1500, "[units]\n" + "a." * 3000 + "b = 1"]


@st.composite
def units_documents(draw: st.DrawFn) -> str:
    kind = draw(st.sampled_from(["mutated", "structured", "deep", "random"]))
    if kind == "mutated":
        return draw(text_mutated(VALID_UNITS))
    if kind == "deep":
        return draw(st.sampled_from(DEEP))
    if kind == "random":
        return draw(st.text(max_size=80))
    units = draw(st.dictionaries(st.sampled_from(["seasonal", "a b", "union", "x\ny", "", "é", "ok-1"]) | st.text(max_size=6),
                                 toml_values | st.lists(st.sampled_from(["a", "b", "c", "zz", "..", "", "A"]), max_size=4),
                                 max_size=3))
    extra = draw(st.dictionaries(st.sampled_from(["other", "Units"]), toml_values, max_size=1))
    return toml_document({"units": units, **extra} if draw(st.booleans()) else {"units": toml_value(units), **extra})


@fuzz(100)
@given(text=units_documents(), raw_bytes=st.sampled_from([None, b"\xff\xfe[units]", b"[units]\na = [\"\x80\"]"]))
def test_units_toml(ws_base, text, raw_bytes):
    path = ws_base.write("units.toml", raw_bytes if raw_bytes is not None else text)
    ws_base.run(["switchfuse", "-d", "base", "--units", path, "--folds", "2"])


@st.composite
def registry_documents(draw: st.DrawFn) -> str:
    kind = draw(st.sampled_from(["mutated", "structured", "structured", "deep"]))
    if kind == "mutated":
        return draw(text_mutated(VALID_REGISTRY))
    if kind == "deep":
        return draw(st.sampled_from(DEEP)).replace("[units]", "[datasets]")
    keys = ["title", "folders", "queries", "refs", "glob", "sort", "gt", "params", "sources", "citation", "thesis",
            "extends", "unknown"]
    entry = draw(st.dictionaries(st.sampled_from(keys), toml_values | st.sampled_from(
        ["queries", "../up", "/abs", "fz", "digits", {"rule": "tolerance", "n": -1}, {"rule": "file", "file": "../x"},
         [{"url": "file:///x", "kind": "page", "sha256": "zz"}], {"sad": {"w": 1}}, {"rule": "vprbench_npy"}]),
        max_size=8))
    name = draw(st.sampled_from(["fz", "FZ", "a b", "..", "x", "a\nb"]) | st.text(max_size=8))
    doc = {"datasets": {name: entry}}
    if draw(st.booleans()):
        doc["datasets"]["other"] = {"extends": draw(st.sampled_from(["fz", "other", "nope"]) | toml_values)}
    return toml_document({"datasets": toml_value(doc["datasets"])}) if draw(st.booleans()) else \
        "\n".join(f"[datasets.{json_key(n)}]\n" + "\n".join(f"{json_key(k)} = {toml_value(v)}" for k, v in e.items())
                  for n, e in doc["datasets"].items()) + "\n"


def json_key(k: str) -> str:
    import json

    return json.dumps(k)


@fuzz(100)
@given(text=registry_documents())
def test_registry_toml(ws, text):
    path = ws.write("registry.toml", text)
    ws.run(["registry", "--registry", path, "--format", "csv"], lake=False)


@fuzz(80)
@given(data=st.data())
def test_data_schema_toml(tmp_path, data):
    from vpr_analytics.paths import SCHEMA_DIR
    from vpr_analytics.schema import TableSchema, _parse

    valid = (SCHEMA_DIR / "scores.toml").read_text()
    raw = data.draw(text_mutated(valid) | st.sampled_from(DEEP) | toml_values.map(lambda v: toml_document({"x": v}))
                    | st.dictionaries(st.sampled_from(["table", "column", "key", "partition_by", "kind", "check_key"]),
                                      toml_values | st.just("scores") | st.just([{"name": "a", "type": "int32"}]),
                                      max_size=5).map(toml_document))
    path = tmp_path / "scores.toml"
    path.write_text(raw, encoding="utf-8", errors="surrogatepass")
    try:
        assert isinstance(_parse(path), TableSchema)
    except VprError as exc:
        assert "\n" not in str(exc)


# --- fetched archives ---------------------------------------------------------------------------

@st.composite
def archives(draw: st.DrawFn) -> bytes:
    members = []
    for _ in range(draw(st.integers(1, 5))):
        kind = draw(st.sampled_from(["file", "file", "dir", "symlink", "hardlink", "fifo", "chardev"]))
        name = draw(st.sampled_from(HOSTILE_NAMES + SAFE_NAMES) | st.text(max_size=10))
        target = draw(st.sampled_from(LINK_TARGETS + SAFE_NAMES))
        claimed = draw(st.none() | st.sampled_from([2**40, 2**33, 10**12]))
        members.append(Member(name, kind, b"png", target, claimed if kind == "file" else None))
    fmt = draw(st.sampled_from(["zip", "tar", "gz", "bz2", "xz"]))
    if fmt == "zip":
        raw = zip_bytes([m for m in members if m.kind in ("file", "dir", "symlink")] or [Member("ds/x", "file")])
        if draw(st.booleans()):
            raw = zip_with_claimed_size(raw, draw(st.sampled_from([2**32 - 1, 2**31, 10**9])))
    else:
        raw = tar_bytes(members, "" if fmt == "tar" else fmt)
    return draw(st.just(raw) | mutated(raw))


def _fetch_registry(ws: Workspace, archive: Path) -> Path:
    """A registry file whose dataset `fz` downloads `archive` (a file:// URL)."""
    return ws.write("registry.toml", (
        '[datasets.fz]\ntitle = "Fuzz"\nfolders = ["ds"]\nqueries = "queries"\nrefs = "refs"\n'
        f'gt = {{ rule = "tolerance", n = 1 }}\nsources = [{{ url = "{archive.as_uri()}" }}]\n'))


def _fetch(ws: Workspace, archive: bytes, suffix: str = ".archive") -> Outcome:
    registry = _fetch_registry(ws, ws.write("ds" + suffix, archive))
    import shutil

    shutil.rmtree(ws.dest, ignore_errors=True)
    outcome = ws.run(["fetch", "fz", "--dest", ws.dest, "--registry", registry, "-q"], lake=False)
    for escaped in [Path("/tmp/escaped-abs.txt"), *(p / "escaped.txt" for p in ws.dest.parents)]:
        assert not escaped.exists(), f"archive member escaped to {escaped}"
    if ws.dest.exists():  # nothing inside dest links out of it
        for p in ws.dest.rglob("*"):
            if p.is_symlink():
                assert p.resolve().is_relative_to(ws.dest.resolve()), f"{p} -> {p.resolve()}"
    return outcome


@fuzz(100)
@given(archive=archives())
def test_fetched_archives(ws, archive):
    _fetch(ws, archive)


def test_valid_archive_unpacks(ws):
    # the control case: the same machinery accepts a well-formed archive
    good = tar_bytes([Member("ds/queries/1.png", "file", b"x"), Member("ds/refs/1.png", "file", b"y"),
                      Member("ds/refs/link.png", "symlink", target="1.png")], "gz")
    assert _fetch(ws, good).code == 0
    assert (ws.dest / "ds" / "queries" / "1.png").read_bytes() == b"x"


@pytest.mark.parametrize("claimed", [2**50, 2**43, 2**33], ids=["1PB", "8TB", "8GB"])
def test_lying_member_sizes_refused_before_writing(ws, claimed):
    # a tar header claiming more data than the archive holds
    members = [Member("ds/queries/1.png", "file", b"x"), Member("ds/refs/0.png", "file", b"y", claimed_size=claimed)]
    assert _fetch(ws, tar_bytes(members)).code == 1
    assert not any(p.is_file() for p in ws.dest.rglob("*") if ".downloads" not in p.parts)


@pytest.mark.parametrize("fmt", ["zip", "tar", "gz"])
def test_archive_larger_than_the_free_space_refused_before_writing(ws, monkeypatch, fmt):
    # truthful sizes too large for the disk (a zip bomb): refused from the declared sizes
    from vpr_analytics.datasets import fetch

    members = [Member("ds/queries/1.png", "file", b"x" * 600), Member("ds/refs/1.png", "file", b"y" * 600)]
    raw = zip_bytes(members) if fmt == "zip" else tar_bytes(members, "" if fmt == "tar" else fmt)
    monkeypatch.setattr(fetch.shutil, "disk_usage", lambda path: SimpleNamespace(total=10**6, used=10**6 - 1000, free=1000))
    outcome = _fetch(ws, raw)
    assert outcome.code == 1 and "1200 bytes in all but" in (outcome.error or "") and "1000 bytes free" in outcome.error
    assert not any(p.is_file() for p in ws.dest.rglob("*") if ".downloads" not in p.parts)


def test_zip_bomb_refused_before_writing(ws):
    # a zip whose member declares 4 GB (sizes patched in both headers) on a disk with less free space
    # would be refused by the free-space check; with more free space zipfile stops at the CRC check
    raw = zip_with_claimed_size(zip_bytes([Member("ds/queries/1.png", "file", b"x" * 100)]), 2**32 - 1)
    outcome = _fetch(ws, raw)
    assert outcome.code == 1
    assert not any(p.is_file() and p.stat().st_size > 1000 for p in ws.dest.rglob("*") if ".downloads" not in p.parts)


# --- SQL files and `vpr sql --file` ------------------------------------------------------------

VALID_SQL = "-- name: fz/q\n-- description: a query\n-- param: dataset the dataset\nSELECT * FROM outcomes WHERE dataset = $dataset\n"


@fuzz(80)
@given(raw=mutated(VALID_SQL.encode()) | st.binary(max_size=60) | st.text(max_size=60).map(str.encode))
def test_sql_files(ws_base, raw):
    from vpr_analytics.sqlfiles import SqlFile, parse_sql_file

    path = ws_base.write("q.sql", raw)
    try:
        assert isinstance(parse_sql_file(path, "fz/q"), SqlFile)
    except VprError as exc:
        assert "\n" not in str(exc)
    ws_base.run(["sql", "--file", path, "--format", "csv"])


# --- names: slugged or refused, never in SQL text, never a path outside the lake -------------

hostile_names = st.sampled_from([
    "x'; DROP TABLE scores; --", 'a"b', "a;b", "../../etc", "..", ".", "a/../../b", "a\\b", "a\x00b", "日本語",
    "café", "a" * 300, " ", "$dataset", "%s", "{0}", "' OR '1'='1", "dataset=x", "--", "x\ny", "ds/technique=t",
]) | st.text(max_size=30)
SLUG = re.compile(r"^[a-z0-9_-]+$")


@fuzz(40)
@given(dataset=hostile_names, technique=hostile_names)
def test_names_are_slugged_or_refused(ws, dataset, technique, monkeypatch_sql):
    seen = monkeypatch_sql
    seen.clear()
    outcome = ingest_matrix_named(ws, dataset, technique)
    metrics = ws.run(["metrics", "-d", dataset, "--format", "csv"])
    if outcome.code == 0:
        assert metrics.code == 0
    lake = Lake(ws.lake)
    if lake.exists() and (ws.lake / "_manifest.json").exists():
        for rel in lake.manifest().files:
            for part in Path(rel).parts[1:-1]:
                assert SLUG.match(part.split("=", 1)[1]), rel
    for name in (dataset, technique):
        if any(c in name for c in "'\";\x00\n"):  # a name that could change SQL if spliced into it
            assert not any(name in text for text in seen), f"raw name {name!r} reached SQL text"


def ingest_matrix_named(ws: Workspace, dataset: str, technique: str) -> Outcome:
    scores = ws.write("ok.npy", npy_bytes(SIM))
    return ws.run(["ingest", "matrix", scores, "-d", dataset, "-t", technique, "--gt-tolerance", "0"])


@pytest.fixture
def monkeypatch_sql(monkeypatch):
    """Every SQL text the engine runs or builds views with, recorded."""
    from vpr_analytics import engine

    seen: list[str] = []
    run, view_sql = engine.DuckDBEngine._execute, engine.view_sql

    def recording_run(self, what, text, duckdb_text, params):
        seen.append(text)
        return run(self, what, text, duckdb_text, params)

    def recording_view_sql(*args, **kwargs):
        text = view_sql(*args, **kwargs)
        seen.append(text)
        return text

    monkeypatch.setattr(engine.DuckDBEngine, "_execute", recording_run)
    monkeypatch.setattr(engine, "view_sql", recording_view_sql)
    return seen


@fuzz(25)
@given(value=hostile_names)
def test_bound_parameters_match_values_exactly(ws_base, value):
    # a value bound as $d is compared as data: no name but the stored slug matches
    from vpr_analytics.engine import Engine

    with Engine(ws_base.lake) as eng:
        n = eng.query("SELECT count(*) AS n FROM datasets WHERE dataset = $d", {"d": value})["n"][0]
        assert n == (1 if value == "base" else 0)
        assert eng.query("SELECT $d AS v", {"d": value})["v"][0] == value



def test_lake_path_with_quotes_is_quoted_in_view_sql(tmp_path):
    # the lake's own path is the one user text spliced into SQL (the views' file lists): quoted there
    ws = Workspace(tmp_path / "a" / "b" / "c" / "it's; DROP TABLE x; --")
    assert ingest_matrix_named(ws, "d", "t").code == 0
    outcome = ws.run(["sql", "SELECT count(*) AS n FROM scores", "--format", "csv"])
    assert outcome.code == 0 and outcome.stdout.splitlines() == ["n", "12"]


# --- the same, through main() in a fresh process: one stderr line, bounded time ----------------

def _subprocess_cases(ws: Workspace) -> dict[str, list]:
    marker = ws.marker
    ok = ws.write("ok.npy", npy_bytes(SIM))
    evil = wrap_in_array(evil_call("os", "system", (f"touch {marker}",), "reduce"), "array")
    huge = npy_with_header({"descr": "<f8", "fortran_order": False, "shape": (10**6, 10**6)}, b"\x00" * 64)
    deep = array_pickle(b"]" * 100_000 + b"a" * 99_999, (3, 2), fill=0)  # a list 100000 deep as an element
    return {
        "evil-pickle": ["ingest", "matrix", ws.write("e.npy", object_npy(evil, (1,))), "-d", "d", "-t", "t",
                        "--gt-tolerance", "0"],
        "huge-npy-shape": ["ingest", "matrix", ws.write("h.npy", huge), "-d", "d", "-t", "t", "--gt-tolerance", "0"],
        "huge-npz-shape": ["ingest", "matrix", ws.write("h.npz", _npz_member("s.npy", huge)), "-d", "d", "-t", "t",
                           "--gt-tolerance", "0"],
        "bytearray-bomb": ["ingest", "matrix", ws.write("b.npy", object_npy(b"cbuiltins\nbytearray\n(J\x00\x00\x00\x7ftR.")),
                           "-d", "d", "-t", "t", "--gt-tolerance", "0"],
        "deep-object-gt": ["ingest", "matrix", ok, "-d", "d", "-t", "t", "--gt",
                           ws.write("g.npy", object_npy(deep, (3, 2)))],
        "csv-huge-field": ["ingest", "matrix", ws.write("c.csv", '"' + "x" * 200000 + "\n1,2\n"), "-d", "d", "-t", "t",
                           "--gt-tolerance", "0"],
        "csv-only-header": ["ingest", "matrix", ws.write("h.csv", "a b c\n"), "-d", "d", "-t", "t", "--gt-tolerance", "0"],
        "gt-csv-huge-ids": ["ingest", "matrix", ok, "-d", "d", "-t", "t", "--gt", ws.write("g.csv", "0,1e300\n1,2\n")],
        "mat-garbage": ["ingest", "descriptors", "-d", "d", "-t", "t", "--queries",
                        ws.write("q.mat", mat_bytes({"d": SIM}, compress=True)[:200] + b"\x00" * 50), "--refs", ok,
                        "--gt-tolerance", "0"],
        "units-deep": ["switchfuse", "-d", "base", "--units", ws.write("u.toml", DEEP[0])],
        "registry-extends-list": ["registry", "--registry", ws.write("r.toml", VALID_REGISTRY.replace(
            'extends = "fz"', "extends = [1]"))],
        "sql-not-utf8": ["sql", "--file", ws.write("q.sql", b"SELECT '\xff'")],
        "long-name": ["ingest", "matrix", ok, "-d", "a" * 300, "-t", "t", "--gt-tolerance", "0"],
        "zip-slip": ["fetch", "fz", "--dest", ws.dest, "-q", "--registry", _fetch_registry(ws, ws.write(
            "slip.zip", zip_bytes([Member("../escaped.txt", "file", b"x")])))],
    }


@pytest.mark.slow
@pytest.mark.parametrize("case", ["evil-pickle", "huge-npy-shape", "huge-npz-shape", "bytearray-bomb",
                                  "deep-object-gt", "csv-huge-field", "csv-only-header", "gt-csv-huge-ids",
                                  "mat-garbage", "units-deep", "registry-extends-list", "sql-not-utf8", "long-name",
                                  "zip-slip"])
def test_main_in_a_subprocess(ws_base, case):
    args = _subprocess_cases(ws_base)[case]
    lake_before = snapshot(ws_base.lake)
    proc = run_main(["--lake", ws_base.lake, *args], cwd=ws_base.root)
    assert_main_failed_cleanly(proc)
    assert not ws_base.marker.exists()
    assert snapshot(ws_base.lake) == lake_before
    assert not (ws_base.root / "escaped.txt").exists()


@pytest.mark.slow
@fuzz(4)
@given(data=st.data())
def test_main_in_a_subprocess_fuzzed(ws_base, data):
    payload = data.draw(hostile_pickles(ws_base.marker))
    raw = data.draw(st.sampled_from([object_npy(payload, (1,)), object_npy(payload, (2, 2))]))
    proc = run_main(["--lake", ws_base.lake, "ingest", "matrix", ws_base.write("s.npy", raw), "-d", "d", "-t", "t",
                     "--gt-tolerance", "0"], cwd=ws_base.root)
    assert_main_failed_cleanly(proc)
    assert not ws_base.marker.exists()


def test_gt_ids_are_checked_against_the_matrix():
    # the guarantee the GT fuzz leans on: ids outside 0..Q-1 / 0..R-1 are refused by GroundTruth itself
    with pytest.raises(VprError, match="ref id 4 is out of range 0..3"):
        GroundTruth.from_pairs(np.array([0]), np.array([4]), 3, 4, kind="t", source="t")
    with pytest.raises(VprError, match="query id -1 is out of range"):
        GroundTruth.from_pairs(np.array([-1]), np.array([0]), 3, 4, kind="t", source="t")
