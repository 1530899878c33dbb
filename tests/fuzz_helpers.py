"""Helpers for the hostile-input fuzz tests: valid files to start from, mutations, hostile
pickles and archives, and the checks that a run of `vpr` failed cleanly.

A clean failure is exit status 1 with one line `Error: ...` (the text `main()` prints for a
`VprError`), no traceback, the lake byte-for-byte as it was, nothing new outside the lake
(or the fetch destination), and no marker file created by a pickle payload.
"""

from __future__ import annotations

import io
import json
import math
import os
import pickle
import resource
import signal
import subprocess
import sys
import tarfile
import traceback
import warnings
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from click.testing import CliRunner
from hypothesis import strategies as st
from numpy.lib import format as npformat

from vpr_analytics.cli.main import cli
from vpr_analytics.errors import VprError, one_line

SUBPROCESS_TIMEOUT = 30  # seconds: a run that takes longer counts as a hang
INPROCESS_TIMEOUT = 30
SUBPROCESS_MEMORY = 6 << 30  # address-space cap of a fuzzed `vpr` process: no terabyte allocation can succeed
MAIN = "from vpr_analytics.cli.main import main; main()"
# main() with the process's peak resident memory (ru_maxrss, KiB) printed on stdout at exit
MEASURED = ("import resource, sys\ntry:\n    from vpr_analytics.cli.main import main; main()\nfinally:\n"
            "    print(f'\\nVPR_PEAK_KB={resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}', file=sys.__stdout__)")


# --- running vpr and judging the outcome -------------------------------------------------

@dataclass
class Outcome:
    code: int
    stdout: str
    error: str | None  # the `Error: ...` text, None on success


class Hang(Exception):
    pass


def _alarm(signum: int, frame: object) -> None:
    raise Hang(f"still running after {INPROCESS_TIMEOUT} s")


def invoke(args: list[str]) -> Outcome:
    """`vpr ARGS` in-process on the click group; an exception other than VprError fails the test.

    `main()` would print such an exception as `Error: internal error: ...`: that is a parser
    letting an unexpected exception through, so it is reported here with its traceback. A
    run still going after INPROCESS_TIMEOUT seconds is interrupted and fails the test.
    """
    previous = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, INPROCESS_TIMEOUT)
    try:
        result = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=True)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    exc = result.exception
    if exc is None:
        return Outcome(0, result.output, None)
    if isinstance(exc, SystemExit):  # click's own usage errors, or a command's sys.exit
        return Outcome(result.exit_code, result.output, None)
    if not isinstance(exc, VprError):
        tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
        raise AssertionError(f"internal error for vpr {args}: {type(exc).__name__}: {exc}\n{tb}")
    return Outcome(1, result.output, f"Error: {one_line(str(exc))}")  # as main() prints it


def assert_clean_error(outcome: Outcome) -> None:
    """Exit 1 with a one-line `Error: ...` message."""
    assert outcome.code == 1, outcome
    assert outcome.error is not None and outcome.error.startswith("Error: ")
    assert "\n" not in outcome.error and "\r" not in outcome.error, f"message is not one line: {outcome.error!r}"
    assert "Traceback" not in outcome.error


def _limit_memory() -> None:  # pragma: no cover - runs in the child
    resource.setrlimit(resource.RLIMIT_AS, (SUBPROCESS_MEMORY, SUBPROCESS_MEMORY))


def run_main(args: list[str], cwd: Path, env: dict[str, str] | None = None, *,
             code: str = MAIN) -> subprocess.CompletedProcess:
    """`vpr ARGS` through `main()` in a fresh, memory-capped process; a hang fails the test."""
    full_env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": str(cwd), "NO_COLOR": "1",
                "PYTHONWARNINGS": "default", **(env or {})}
    try:
        return subprocess.run([sys.executable, "-c", code, *[str(a) for a in args]], cwd=cwd, env=full_env,
                              capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT, preexec_fn=_limit_memory)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"vpr {args} still running after {SUBPROCESS_TIMEOUT} s") from None


def run_measured(args: list[str], cwd: Path, env: dict[str, str] | None = None) -> tuple[subprocess.CompletedProcess, float]:
    """`run_main`, and the process's peak resident memory in MB (ru_maxrss); the marker is cut from stdout."""
    proc = run_main(args, cwd, env, code=MEASURED)
    head, sep, peak = proc.stdout.rpartition("\nVPR_PEAK_KB=")
    assert sep, f"no peak memory reported: {proc.stdout!r} {proc.stderr!r}"
    proc.stdout = head
    return proc, int(peak.strip()) / 1024


def assert_main_failed_cleanly(proc: subprocess.CompletedProcess) -> None:
    """Exit 1, stderr exactly one line `Error: ...`, never a traceback or an internal error."""
    assert "Traceback" not in proc.stderr, proc.stderr
    assert "internal error" not in proc.stderr, proc.stderr
    lines = proc.stderr.splitlines()
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert len(lines) == 1 and lines[0].startswith("Error: "), proc.stderr


# --- what a run may touch -----------------------------------------------------------------

def listing(root: Path, *, skip: tuple[Path, ...] = ()) -> dict[str, int | None]:
    """Every path under `root` outside the `skip` folders: file size, None for folders."""
    out: dict[str, int | None] = {}
    for dirpath, dirs, files in os.walk(root):
        here = Path(dirpath)
        dirs[:] = [d for d in dirs if here / d not in skip]
        for name in dirs:
            out[str((here / name).relative_to(root))] = None
        for name in files:
            p = here / name
            out[str(p.relative_to(root))] = p.lstat().st_size
    return out


# --- mutations of valid bytes -------------------------------------------------------------

@st.composite
def mutated(draw: st.DrawFn, data: bytes) -> bytes:
    """`data` truncated, bit-flipped, with bytes inserted, deleted or overwritten (1-4 edits)."""
    buf = bytearray(data)
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["truncate", "flip", "insert", "delete", "overwrite"]))
        at = draw(st.integers(0, max(len(buf) - 1, 0)))
        if op == "truncate":
            del buf[at:]
        elif op == "flip" and buf:
            buf[at] ^= 1 << draw(st.integers(0, 7))
        elif op == "insert":
            buf[at:at] = draw(st.binary(min_size=1, max_size=16))
        elif op == "delete":
            del buf[at:at + draw(st.integers(1, 16))]
        else:
            chunk = draw(st.binary(min_size=1, max_size=16))
            buf[at:at + len(chunk)] = chunk
    return bytes(buf)


# --- valid files --------------------------------------------------------------------------

def npy_bytes(array: np.ndarray) -> bytes:
    fh = io.BytesIO()
    np.save(fh, array, allow_pickle=array.dtype.hasobject)
    return fh.getvalue()


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    fh = io.BytesIO()
    np.savez(fh, **arrays)
    return fh.getvalue()


def npy_with_header(header: dict, data: bytes) -> bytes:
    """A .npy file with the header dict given verbatim (shape, descr) and the raw `data` after it."""
    fh = io.BytesIO()
    npformat.write_array_header_1_0(fh, header)
    return fh.getvalue() + data


def csv_bytes(matrix: np.ndarray, sep: str = ",", header: bool = False) -> bytes:
    lines = [sep.join(f"r{j}" for j in range(matrix.shape[1]))] if header else []
    lines += [sep.join(repr(float(v)) for v in row) for row in matrix]
    return ("\n".join(lines) + "\n").encode()


def parquet_bytes(table: pa.Table) -> bytes:
    sink = io.BytesIO()
    pq.write_table(table, sink)
    return sink.getvalue()


def mat_bytes(arrays: dict[str, np.ndarray], compress: bool = False) -> bytes:
    import scipy.io

    fh = io.BytesIO()
    scipy.io.savemat(fh, arrays, do_compression=compress)
    return fh.getvalue()


def vprbench_precomputed(sim: np.ndarray) -> np.ndarray:
    """VPR-Bench's 6-element object array: query ids, top-1 ids, top-1 scores, matrix, timings."""
    out = np.empty(6, dtype=object)
    out[:] = [np.arange(sim.shape[0]), sim.argmax(1), sim.max(1), sim, 0.5, 0.25]
    return out


def vprbench_gt(lists: list[list[int]]) -> np.ndarray:
    gt = np.empty((len(lists), 2), dtype=object)
    for i, refs in enumerate(lists):
        gt[i, 0], gt[i, 1] = i, list(refs)
    return gt


# --- hostile pickles ----------------------------------------------------------------------

def _str_arg(text: str) -> bytes:
    """Protocol-0 unicode string push (`V...\\n`), raw-unicode-escaped as pickle expects."""
    return b"V" + text.encode("raw_unicode_escape").replace(b"\\", b"\\u005c").replace(b"\n", b"\\u000a") + b"\n"


def calls(marker: Path) -> list[tuple[str, str, tuple[str, ...]]]:
    """(module, name, string args): calls that would create `marker` if a pickle could make them."""
    m = str(marker)
    py = f"open({m!r}, 'w').close()"
    return [
        ("os", "system", (f"touch {m}",)),
        ("posix", "system", (f"touch {m}",)),
        ("subprocess", "getoutput", (f"touch {m}",)),
        ("subprocess", "getstatusoutput", (f"touch {m}",)),
        ("builtins", "eval", (py,)),
        ("builtins", "exec", (py,)),
        ("__builtin__", "eval", (py,)),  # Python 2 spelling, mapped to builtins
        ("builtins", "open", (m, "w")),
        ("io", "open", (m, "w")),
        ("_io", "open", (m, "w")),
        ("codecs", "open", (m, "w")),
        ("numpy", "memmap", (m, "w+")),
        ("numpy", "savetxt", (m, "1")),
        ("os", "popen", (f"touch {m}",)),
        ("pty", "spawn", (f"/usr/bin/touch {m}",)),
    ]


WEIRD_GLOBALS = [
    ("", ""), (".", "system"), ("os.path", "join"), ("os\x00", "system"), ("__main__", "Evil"),
    ("../../os", "system"), ("builtins", "getattr"), ("builtins", "__import__"), ("pickle", "loads"),
    ("copyreg", "_reconstructor"), ("copy_reg", "_reconstructor"), ("functools", "partial"),
    ("operator", "attrgetter"), ("numpy", "load"), ("numpy.testing._private.utils", "runstring"),
    ("numpy.core.multiarray", "_reconstruct\nx"), ("numpy", "ndarray.__new__"), ("builtins", "list.__new__"),
]


def _global(module: str, name: str, stack: bool) -> bytes:
    if stack:  # STACK_GLOBAL takes two strings from the stack (protocol 4)
        return _str_arg(module) + _str_arg(name) + b"\x93"
    return b"c" + module.encode("utf-8", "surrogatepass") + b"\n" + name.encode("utf-8", "surrogatepass") + b"\n"


def evil_call(module: str, name: str, args: tuple[str, ...], form: str) -> bytes:
    """Opcodes calling module.name(*args) by REDUCE, INST, OBJ, NEWOBJ, NEWOBJ_EX or BUILD."""
    pushed = b"".join(_str_arg(a) for a in args)
    if form == "reduce":
        return _global(module, name, False) + b"(" + pushed + b"tR"
    if form == "stack_global":
        return _global(module, name, True) + b"(" + pushed + b"tR"
    if form == "inst":
        return b"(" + pushed + b"i" + module.encode("utf-8", "surrogatepass") + b"\n" + name.encode("utf-8", "surrogatepass") + b"\n"
    if form == "obj":
        return b"(" + _global(module, name, False) + pushed + b"o"
    if form == "newobj":
        return _global(module, name, False) + b"(" + pushed + b"t\x81"
    if form == "newobj_ex":
        return _global(module, name, False) + b"(" + pushed + b"t}\x92"
    # build: an allowed object, then BUILD with the call's result as its state
    return b"cbuiltins\nlist\n)R" + _global(module, name, False) + b"(" + pushed + b"tRb"


FORMS = ["reduce", "stack_global", "inst", "obj", "newobj", "newobj_ex", "build"]
_SENTINEL = 987654321
_ARRAY_PICKLE = pickle.dumps(np.array([_SENTINEL], dtype=object), protocol=0)  # numpy's own, protocol 0
assert f"I{_SENTINEL}\n".encode() in _ARRAY_PICKLE


def array_pickle(core: bytes, shape: tuple[int, ...] = (1,), fill: object = 1.0) -> bytes:
    """numpy's own protocol-0 pickle of an object array of `shape`, its first element the opcodes `core`."""
    arr = np.full(shape, fill, dtype=object)
    arr.reshape(-1)[0] = _SENTINEL
    raw = pickle.dumps(arr, protocol=0)
    return raw.replace(f"I{_SENTINEL}\n".encode(), core, 1)


def wrap_in_array(core: bytes, how: str) -> bytes:
    """The call on its own, as an element of a list, or as the element of numpy's own object-array pickle."""
    if how == "bare":
        return core + b"."
    if how == "list":
        return b"\x80\x02(lp0\nI1\na" + core + b"a."
    return _ARRAY_PICKLE.replace(f"I{_SENTINEL}\n".encode(), core)


OPCODE_SOUP = [b"(", b")", b"]", b"}", b"t", b"l", b"d", b"a", b"e", b"s", b"u", b"R", b"b", b"o", b"\x81",
               b"\x92", b"\x93", b"0", b"1", b"2", b"N", b"\x88", b"\x89", b"I1\n", b"I-1\n", b"J\xff\xff\xff\x7f",
               b"K\x05", b"M\xff\xff", b"F1.5\n", b"Vx\n", b"S'x'\n", b"U\x03abc", b"C\x02ab", b"q\x00", b"h\x00",
               b"p0\n", b"g0\n", b"\x94", b"j\x00\x00\x00\x00", b"\x82\x01", b"\x83\x01\x00", b"\x84\x01\x00\x00\x00",
               b"Pid\n", b"Q", b"\x85", b"\x86", b"\x87", b"\x8a\x01\x01", b"\x8c\x01x", b"\x8e\x00\x00\x00\x00\x00\x00\x00\x00",
               b"\x95\x00\x00\x00\x00\x00\x00\x00\x00", b"\x96\x00\x00\x00\x00\x00\x00\x00\x00", b"\x97", b"\x98",
               b"cbuiltins\nlist\n", b"cnumpy\ndtype\n", b"cnumpy\nndarray\n", b"cbuiltins\nbytearray\n",
               b"cnumpy.core.multiarray\n_reconstruct\n", b"cnumpy.core.multiarray\nscalar\n", b"c_codecs\nencode\n",
               b"cbuiltins\nbytes\n", b"J\x00\x00\x00\x7f", b"\x8a\x09" + b"\xff" * 9]


@st.composite
def hostile_pickles(draw: st.DrawFn, marker: Path) -> bytes:
    """A pickle naming a disallowed global (that would create `marker`), or an opcode soup."""
    kind = draw(st.sampled_from(["call", "call", "weird", "soup"]))
    if kind == "call":
        module, name, args = draw(st.sampled_from(calls(marker)))
        return wrap_in_array(evil_call(module, name, args, draw(st.sampled_from(FORMS))),
                             draw(st.sampled_from(["bare", "list", "array"])))
    if kind == "weird":
        module, name = draw(st.sampled_from(WEIRD_GLOBALS) | st.tuples(st.text(max_size=20), st.text(max_size=20)))
        return wrap_in_array(evil_call(module, name, ("x",), draw(st.sampled_from(FORMS))),
                             draw(st.sampled_from(["bare", "list", "array"])))
    ops = draw(st.lists(st.sampled_from(OPCODE_SOUP), min_size=1, max_size=30))
    return draw(st.sampled_from([b"", b"\x80\x02", b"\x80\x04", b"\x80\x05"])) + b"".join(ops) + b"."


def object_npy(payload: bytes, shape: tuple[int, ...] = (1,)) -> bytes:
    """A .npy file with an object-dtype header followed by the pickle bytes `payload`."""
    return npy_with_header({"descr": "|O", "fortran_order": False, "shape": shape}, payload)


# --- TOML text from Python values ---------------------------------------------------------

def toml_value(v: object) -> str:
    """TOML inline syntax for str, bool, int, float, list and dict (as an inline table)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    assert isinstance(v, dict)
    return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"


def toml_document(tables: dict[str, object]) -> str:
    """Top-level keys: dicts become `[name]` tables (their keys inline), others `key = value`."""
    lines = [f"{json.dumps(k)} = {toml_value(v)}" for k, v in tables.items() if not isinstance(v, dict)]
    for k, v in tables.items():
        if isinstance(v, dict):
            lines.append(f"[{json.dumps(k)}]")
            lines += [f"{json.dumps(kk)} = {toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"


# every value TOML can hold (datetimes aside), nested a little
toml_scalars = (st.text(max_size=12) | st.booleans() | st.integers(-(2**63), 2**63 - 1)
                | st.floats(allow_nan=True) | st.sampled_from(["", "..", "/etc", "a/../..", "x\x00y"]))
toml_values = st.recursive(toml_scalars, lambda inner: st.lists(inner, max_size=4)
                           | st.dictionaries(st.text(max_size=8), inner, max_size=4), max_leaves=12)


@st.composite
def text_mutated(draw: st.DrawFn, text: str) -> str:
    """`text` with 1-4 characters of TOML syntax inserted, deleted or replaced."""
    chars = list(text)
    for _ in range(draw(st.integers(1, 4))):
        at = draw(st.integers(0, max(len(chars) - 1, 0)))
        c = draw(st.sampled_from(list("[]{}=\",.'\n#\\ ") + ["\x00", "é", "[[", "\"\"\""]))
        op = draw(st.sampled_from(["insert", "delete", "replace"]))
        if op == "insert":
            chars.insert(at, c)
        elif chars:
            chars[at:at + 1] = [] if op == "delete" else [c]
    return "".join(chars)


# --- archives -----------------------------------------------------------------------------

@dataclass
class Member:
    name: str
    kind: str  # file | dir | symlink | hardlink | fifo | chardev
    data: bytes = b""
    target: str = ""
    claimed_size: int | None = None  # a tar header that lies about the size (data truncated)


def tar_bytes(members: list[Member], compression: str = "") -> bytes:
    raw = io.BytesIO()
    with tarfile.open(fileobj=raw, mode="w", format=tarfile.GNU_FORMAT) as tf:
        for m in members:
            info = tarfile.TarInfo(m.name)
            info.type = {"file": tarfile.REGTYPE, "dir": tarfile.DIRTYPE, "symlink": tarfile.SYMTYPE,
                         "hardlink": tarfile.LNKTYPE, "fifo": tarfile.FIFOTYPE, "chardev": tarfile.CHRTYPE}[m.kind]
            info.linkname = m.target
            if m.kind == "file":
                info.size = len(m.data)
                if m.claimed_size is not None:  # header only, then the short data: a lying size
                    info.size = m.claimed_size
                    tf.fileobj.write(info.tobuf(tf.format, tf.encoding, tf.errors) + m.data)
                    tf.offset += len(info.tobuf(tf.format, tf.encoding, tf.errors)) + len(m.data)
                    continue
                tf.addfile(info, io.BytesIO(m.data))
            else:
                tf.addfile(info)
    data = raw.getvalue()
    if compression == "gz":
        import gzip
        return gzip.compress(data)
    if compression == "bz2":
        import bz2
        return bz2.compress(data)
    if compression == "xz":
        import lzma
        return lzma.compress(data)
    return data


def zip_bytes(members: list[Member]) -> bytes:
    raw = io.BytesIO()
    with zipfile.ZipFile(raw, "w") as zf, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # duplicate member names are part of the fuzz
        for m in members:
            info = zipfile.ZipInfo(m.name + ("/" if m.kind == "dir" and not m.name.endswith("/") else ""))
            if m.kind == "symlink":
                info.external_attr = (0o120777 << 16)
                zf.writestr(info, m.target)
            elif m.kind == "dir":
                info.external_attr = (0o40755 << 16) | 0x10
                zf.writestr(info, b"")
            else:
                zf.writestr(info, m.data)
    return raw.getvalue()


def zip_with_claimed_size(data: bytes, claimed: int) -> bytes:
    """A stored zip whose first member's sizes (local and central headers) claim `claimed` bytes."""
    buf = bytearray(data)
    le = claimed.to_bytes(4, "little")
    local = buf.find(b"PK\x03\x04")
    buf[local + 22:local + 26] = le  # uncompressed size
    central = buf.find(b"PK\x01\x02")
    buf[central + 24:central + 28] = le
    return bytes(buf)


HOSTILE_NAMES = ["../escaped.txt", "/tmp/escaped-abs.txt", "a/../../escaped.txt", "..\\escaped.txt",
                 "C:\\escaped.txt", "C:escaped.txt", "./../escaped.txt", "ds/../../escaped.txt", "~/escaped.txt",
                 "ds/queries/../../../escaped.txt", "\\\\server\\share\\escaped.txt"]
SAFE_NAMES = ["ds", "ds/queries", "ds/refs", "ds/queries/1.png", "ds/refs/1.png", "ds/readme.txt", "other/x.txt"]
LINK_TARGETS = ["..", "../..", "/", "/etc/passwd", "/tmp", "ds/../..", "queries", ".", "../../escaped.txt",
                "refs/../../..", "x" * 50]


def pickle_is_live(data: bytes, marker: Path) -> bool:
    """True when the standard unpickler, given `data`, creates `marker` (the payload is real)."""
    marker.unlink(missing_ok=True)
    try:
        result = pickle.loads(data)
        if isinstance(result, subprocess.Popen):
            result.wait()
    except Exception:
        pass
    return marker.exists()
