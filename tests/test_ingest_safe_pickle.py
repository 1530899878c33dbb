"""The restricted .npy/.npz loader: plain data loads, pickles that would run code are refused."""

from __future__ import annotations

import io
import os
import pickle
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from conftest import VPRBENCH
from numpy.lib import format as npformat

from vpr_analytics.errors import VprError
from vpr_analytics.ingest.safe_pickle import load_npy, load_npz


def write_object_npy(path: Path, payload: bytes, shape: tuple[int, ...] = (1,)) -> Path:
    """A .npy file with an object-dtype header followed by the pickle bytes `payload`."""
    with open(path, "wb") as fh:
        npformat.write_array_header_1_0(fh, {"descr": "|O", "fortran_order": False, "shape": shape})
        fh.write(payload)
    return path


class RunsCommand:
    """Unpickling calls `func(*args)`: the classic code-execution pickle."""

    def __init__(self, func, *args):
        self.func, self.args = func, args

    def __reduce__(self):
        return self.func, self.args


def payloads(marker: Path) -> dict[str, tuple[bytes, str]]:
    """Name -> (pickle bytes that would create `marker`, the global the loader must refuse)."""
    touch = f"touch {marker}"
    py = f"open({str(marker)!r}, 'w').close()"
    system = os.system.__module__ + ".system"  # posix.system on Linux
    return {
        # protocol 0 by hand: GLOBAL 'os system', MARK, unicode arg, TUPLE, REDUCE, STOP
        "os.system": (b"cos\nsystem\n(V" + touch.encode() + b"\ntR.", "os.system"),
        "posix.system": (pickle.dumps(RunsCommand(os.system, touch), protocol=2), system),
        "builtins.exec": (pickle.dumps(RunsCommand(exec, py), protocol=2), "builtins.exec"),
        "builtins.eval": (pickle.dumps(RunsCommand(eval, py), protocol=4), "builtins.eval"),
        "subprocess.call": (pickle.dumps(RunsCommand(subprocess.call, ["touch", str(marker)]), protocol=3),
                            "subprocess.call"),
        "subprocess.Popen": (pickle.dumps(RunsCommand(subprocess.Popen, ["touch", str(marker)]), protocol=0),
                             "subprocess.Popen"),
        # hidden inside a legitimate object array, as one element of it
        "nested system": (pickle.dumps(np.array([1, RunsCommand(os.system, touch)], dtype=object), protocol=2),
                          system),
        # Python 2 spelling: `__builtin__` is mapped to builtins before the check
        "py2 __builtin__.eval": (b"c__builtin__\neval\n(V" + py.encode() + b"\ntR.", "builtins.eval"),
    }


def test_payloads_are_live(tmp_path):
    # the plain unpickler really runs these payloads: otherwise the refusal test proves nothing
    for name, (data, _) in payloads(tmp_path / "m").items():
        marker = tmp_path / "m"
        marker.unlink(missing_ok=True)
        result = pickle.loads(data)
        if isinstance(result, subprocess.Popen):
            result.wait()
        assert marker.exists(), name


@pytest.mark.parametrize("name", list(payloads(Path("x"))))
def test_code_running_pickle_is_refused_and_nothing_ran(tmp_path, name):
    marker = tmp_path / "marker"
    data, refused = payloads(marker)[name]
    path = write_object_npy(tmp_path / "evil.npy", data)
    with pytest.raises(VprError, match=r"evil\.npy: refuses to load \S+: pickles can run code") as info:
        load_npy(path)
    assert f"refuses to load {refused}:" in str(info.value)
    assert "\n" not in str(info.value)
    assert not marker.exists()


def test_refused_inside_npz_member(tmp_path):
    marker = tmp_path / "marker"
    buf = io.BytesIO()
    npformat.write_array_header_1_0(buf, {"descr": "|O", "fortran_order": False, "shape": (1,)})
    buf.write(payloads(marker)["os.system"][0])
    with zipfile.ZipFile(tmp_path / "evil.npz", "w") as zf:
        zf.writestr("ok.npy", _npy_bytes(np.arange(3)))
        zf.writestr("bad.npy", buf.getvalue())
    archive = load_npz(tmp_path / "evil.npz")  # members are read when looked up, one at a time
    np.testing.assert_array_equal(archive["ok"], np.arange(3))
    with pytest.raises(VprError, match=r"evil\.npz\[bad\]: refuses to load os\.system: pickles can run code"):
        archive["bad"]
    assert not marker.exists()


def _npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a, allow_pickle=False)
    return buf.getvalue()


def test_plain_object_array_round_trips(tmp_path):
    inner = np.arange(6, dtype=np.float32).reshape(2, 3)
    value = np.empty(7, dtype=object)
    value[:] = [inner, [0, [1, 2]], 3.5, "text", {"a": (1, 2)}, {1, 2}, np.float64(2.25)]
    for proto in (2, 3, 4, 5):
        path = write_object_npy(tmp_path / f"p{proto}.npy", pickle.dumps(value, protocol=proto), shape=(7,))
        got = load_npy(path)
        assert got.dtype == object and got.shape == (7,)
        np.testing.assert_array_equal(got[0], inner)
        assert got[0].dtype == np.float32
        assert list(got[1:6]) == [[0, [1, 2]], 3.5, "text", {"a": (1, 2)}, {1, 2}]
        assert got[6] == 2.25 and isinstance(got[6], np.float64)


def test_numeric_npy_and_npz_load_without_pickle(tmp_path):
    a = np.arange(12, dtype=np.int16).reshape(3, 4)
    np.save(tmp_path / "a.npy", a)
    np.savez(tmp_path / "b.npz", first=a, second=a.T.copy())
    np.testing.assert_array_equal(load_npy(tmp_path / "a.npy"), a)
    got = load_npz(tmp_path / "b.npz")
    assert sorted(got) == ["first", "second"]
    np.testing.assert_array_equal(got["second"], a.T)


@pytest.mark.parametrize("content,problem", [
    (b"not a numpy file at all", "not a readable .npy file"),
    (b"", "not a readable .npy file"),
])
def test_corrupt_files(tmp_path, content, problem):
    (tmp_path / "c.npy").write_bytes(content)
    with pytest.raises(VprError, match=problem):
        load_npy(tmp_path / "c.npy")


def test_truncated_pickle_and_wrong_shape(tmp_path):
    data = pickle.dumps(np.array([[1], [2, 3]], dtype=object), protocol=2)
    with pytest.raises(VprError, match="corrupt pickled object array"):
        load_npy(write_object_npy(tmp_path / "t.npy", data[: len(data) // 2], shape=(2,)))
    with pytest.raises(VprError, match=r"header says shape \(5,\)"):
        load_npy(write_object_npy(tmp_path / "s.npy", data, shape=(5,)))
    with pytest.raises(VprError, match="holds a dict, not a numpy array"):
        load_npy(write_object_npy(tmp_path / "d.npy", pickle.dumps({"a": 1}, protocol=2)))


def test_missing_and_bad_npz(tmp_path):
    with pytest.raises(VprError, match="no such file"):
        load_npy(tmp_path / "none.npy")
    with pytest.raises(VprError, match="no such file"):
        load_npz(tmp_path / "none.npz")
    (tmp_path / "bad.npz").write_bytes(b"PK broken")
    with pytest.raises(VprError, match="not a readable .npz archive"):
        load_npz(tmp_path / "bad.npz")


def test_real_python2_pickles_load():
    path = VPRBENCH / "precomputed_matches" / "corridor" / "HOG" / "precomputed_data_corrected.npy"
    if not path.exists():
        pytest.skip(f"real data not found at {path}")
    data = load_npy(path)
    assert data.shape == (6,) and data[3].shape == (111, 111)
    gt = load_npy(VPRBENCH / "datasets" / "corridor" / "ground_truth_new.npy")
    assert gt.shape == (111, 2) and list(gt[0, 1]) == [0, 1, 2]


def test_dtype_bytes_counts_what_numpy_allocates():
    from vpr_analytics.ingest.safe_pickle import dtype_bytes

    # 16384 x 8192 object pointers of 8 bytes: 2**14 * 2**13 * 2**3 = 2**30
    assert dtype_bytes(np.dtype(("O", (16384, 8192)))) == 2**30
    # a structured record: 4 + 2 x 3 x 8 = 52 bytes
    assert dtype_bytes(np.dtype([("a", "<i4"), ("b", "<f8", (2, 3))])) == 52
    # a dtype rebuilt to claim 8 bytes while its sub-array is 1000 x 1000 objects
    lying = np.dtype("V8", False, True)
    lying.__setstate__((3, "|", (np.dtype("O"), (1000, 1000)), None, None, 8, 1, 63))
    assert lying.itemsize == 8 and dtype_bytes(lying) == 8 * 10**6


def test_implied_elements_counts_shared_lists_at_every_use():
    from vpr_analytics.ingest.safe_pickle import implied_elements

    inner = [1.0, 2.0, 3.0]
    # root list (1) + 4 references to inner (4 x (1 + 3)) = 17
    assert implied_elements([inner] * 4, "x", 100) == 17
    with pytest.raises(VprError, match="implies 17 elements"):
        implied_elements([inner] * 4, "x", 16)
    loop: list = []
    loop.append(loop)
    with pytest.raises(VprError, match="contains itself"):
        implied_elements(loop, "x", 100)
    deep: list = []
    for _ in range(100_000):  # no recursion: a list nested 100000 deep is walked iteratively
        deep = [deep]
    assert implied_elements(deep, "x", 10**6) == 100_001


def test_a_dtype_used_by_an_array_cannot_be_rebuilt(tmp_path):
    # BUILD on a dtype an array already uses would make numpy read past the array's buffer:
    # dtype('V8') (memo 1), an array of it with 8 bytes of data, then BUILD on memo 1 claiming 1 MiB
    state = b"(K\x03X\x01\x00\x00\x00|NNNJ\x00\x00\x10\x00K\x01K\x00tb"
    hostile = (b"\x80\x02cnumpy\ndtype\nX\x02\x00\x00\x00V8\x89\x88\x87R" + b"q\x01"
               + b"cnumpy.core.multiarray\n_reconstruct\ncnumpy\nndarray\nK\x00\x85C\x01b\x87R"
               + b"(K\x01K\x01\x85h\x01\x89C\x08\x00\x00\x00\x00\x00\x00\x00\x00tb0" + b"h\x01" + state + b".")
    path = write_object_npy(tmp_path / "rebuild.npy", hostile)
    with pytest.raises(VprError, match="BUILD on a .* that is not a new numpy array or dtype"):
        load_npy(path)
