"""CSV score matrices and GT pairs, read only as what they unambiguously are.

A score CSV is either
- long: a header `query_id,ref_id,similarity` (any order and case, a UTF-8 byte-order
  mark and spaces around names allowed), then one row per (query, ref) pair, every pair
  exactly once; or
- wide: one row per query, one column per reference, with a header row of names or none.
  The first row is a header only when none of its fields is a number, data only when all
  are; a row mixing both is refused.
A GT CSV holds pairs `query_id,ref_id`: a header with exactly those names (any order), or
no header and exactly two columns. A repeated pair is an error naming it and its line.
Separators: `,`, tab, `;` or runs of spaces, whichever the first line uses.
"""

from __future__ import annotations

import csv
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import VprError

LONG_COLUMNS = ("query_id", "ref_id", "similarity")
GT_COLUMNS = ("query_id", "ref_id")
BOM = "\ufeff"


@dataclass
class CsvTable:
    """The numbers of a CSV file, its header (None if it has none) and where each row came from."""

    path: Path
    sep: str
    header: list[str] | None
    data: np.ndarray  # float64, rows x columns

    def line_of(self, row: int) -> int:
        """The 1-based line of data row `row` (blank lines and quoted line breaks counted)."""
        first = 1 if self.header is None else 2
        if self.sep == " ":
            return first + row
        with open(self.path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh, delimiter=self.sep)
            for index, _ in enumerate(reader):
                if index == row + first - 1:
                    return reader.line_num
        return first + row

    def column(self, name: str) -> np.ndarray:
        assert self.header is not None
        return self.data[:, [h.lower() for h in self.header].index(name)]


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _first_line(path: Path) -> tuple[str, list[str]]:
    """The separator and the fields of the first line (BOM stripped)."""
    try:
        with open(path, "rb") as fh:
            raw = fh.readline(1 << 20)
    except OSError as exc:
        raise VprError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise VprError(f"{path}: is UTF-16 text; save it as UTF-8 CSV")
    try:
        first = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise VprError(f"{path}: line 1 is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    first = first.lstrip(BOM)
    if not first.strip():
        raise VprError(f"{path}: empty CSV file" if not raw.strip() else f"{path}: line 1 is empty; expected a header "
                       "or the first row of numbers")
    sep = next((s for s in (",", "\t", ";") if s in first), " ")
    if sep == " ":
        return sep, first.split()
    try:
        fields = next(csv.reader([first.strip("\r\n")], delimiter=sep))
    except (csv.Error, StopIteration) as exc:
        raise VprError(f"{path}: not a readable CSV table ({exc})") from None
    return sep, [f.strip() for f in fields]


def _has_header(path: Path, fields: list[str]) -> bool:
    """True for a row of names, False for a row of numbers; anything in between is refused."""
    numbers = [_is_number(f) for f in fields if f]
    if numbers and all(numbers):
        return False
    if not any(numbers):
        if "" in fields:
            raise VprError(f"{path}: line 1 is a header with an empty column name (column {fields.index('') + 1}); "
                           "expected one name per column (a pandas index column? save with index=False)")
        return True
    shown = ", ".join(fields[:6]) + (", ..." if len(fields) > 6 else "")
    raise VprError(f"{path}: line 1 ({shown}) mixes names and numbers; expected a header of column names "
                   "or a first row of numbers")


def read_csv_table(path: Path) -> CsvTable:
    """Every row of the CSV as float64 numbers, with its header when line 1 is one."""
    import polars as pl

    sep, fields = _first_line(path)
    header = _has_header(path, fields)
    try:
        if sep == " ":
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # "input contained no data": reported as an empty table
                data = np.loadtxt(path, ndmin=2, skiprows=int(header), dtype=np.float64, encoding="utf-8-sig")
        else:  # polars strips a UTF-8 BOM itself
            frame = pl.read_csv(path, has_header=header, separator=sep, infer_schema_length=0)
            data = frame.select(pl.all().str.strip_chars().cast(pl.Float64, strict=True)).to_numpy()
    except (pl.exceptions.PolarsError, ValueError, OSError, UnicodeDecodeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise VprError(f"{path}: not a numeric CSV table ({first})") from None
    return CsvTable(path, sep, fields if header else None, np.atleast_2d(np.asarray(data, dtype=np.float64)))


def _names(table: CsvTable) -> list[str]:
    return [h.lower() for h in table.header or []]


def score_matrix_csv(path: Path) -> np.ndarray:
    """A Q x R matrix from a long or a wide score CSV (see the module docstring)."""
    table = read_csv_table(path)
    names = _names(table)
    if sorted(names) == sorted(LONG_COLUMNS):
        return pivot_long(table.column("query_id"), table.column("ref_id"), table.column("similarity"), str(path),
                          lambda i: f"line {table.line_of(i)}")
    if set(names) & set(LONG_COLUMNS[:2]):
        raise VprError(f"{path}: header {','.join(table.header or [])} names query_id/ref_id but is not the long "
                       f"format's {','.join(LONG_COLUMNS)}; expected that header, or one column per reference")
    return table.data


def gt_pairs_csv(path: Path) -> tuple[np.ndarray, np.ndarray, Callable[[int], str]]:
    """query ids, ref ids (float64, checked integers) and each row's line, from a GT pairs CSV."""
    table = read_csv_table(path)
    names = _names(table)
    if table.header is not None and sorted(names) != sorted(GT_COLUMNS):
        raise VprError(f"{path}: header {','.join(table.header)} is not query_id,ref_id; expected exactly those "
                       "two names (any order), or no header and two columns")
    if table.data.ndim != 2 or table.data.shape[1] != 2:
        raise VprError(f"{path}: a GT CSV has two columns query_id, ref_id; got {table.data.shape[1]}")
    if table.header is None:
        q, r = table.data[:, 0], table.data[:, 1]
    else:
        q, r = table.column("query_id"), table.column("ref_id")
    return q, r, lambda i: f"line {table.line_of(i)}"


def check_ids(ids: np.ndarray, name: str, source: str, where: Callable[[int], str]) -> np.ndarray:
    """`ids` as int64 after checking they are integers in 0 .. 2**31 - 1."""
    ids = np.asarray(ids)
    bad = ~np.isfinite(ids) | (ids != np.round(ids)) | (ids < 0) | (ids >= 2**31) if ids.dtype.kind == "f" \
        else (ids < 0) | (ids >= 2**31)
    if bad.any():
        i = int(np.argmax(bad))
        value = float(ids[i])
        shown = str(int(value)) if np.isfinite(value) and value == int(value) else repr(value)
        raise VprError(f"{source}: {where(i)}: {name} {shown} is not an integer id in 0..{2**31 - 1}")
    return ids.astype(np.int64)


def first_duplicate(q: np.ndarray, r: np.ndarray, n_r: int) -> tuple[int, int] | None:
    """(row of the first repeated pair in file order, row of its first occurrence), or None."""
    flat = q.astype(np.int64) * n_r + r.astype(np.int64)
    order = np.argsort(flat, kind="stable")
    repeated = np.flatnonzero(flat[order][1:] == flat[order][:-1]) + 1
    if not repeated.size:
        return None
    later = int(order[repeated].min())
    return later, int(np.flatnonzero(flat == flat[later])[0])


def pivot_long(q_ids: np.ndarray, r_ids: np.ndarray, sims: np.ndarray, source: str,
               where: Callable[[int], str]) -> np.ndarray:
    """Pivot (query_id, ref_id, similarity) rows into a full Q x R matrix: every pair exactly once."""
    if np.asarray(q_ids).size == 0:
        raise VprError(f"{source}: the score table is empty")
    q = check_ids(q_ids, "query_id", source, where)
    r = check_ids(r_ids, "ref_id", source, where)
    n_q, n_r = int(q.max()) + 1, int(r.max()) + 1
    dup = first_duplicate(q, r, n_r)
    if dup is not None:
        later, first = dup
        raise VprError(f"{source}: {where(later)}: duplicate pair (query_id {q[later]}, ref_id {r[later]}), "
                       f"first given on {where(first)}; long-format scores hold every pair exactly once")
    if q.size != n_q * n_r:
        flat = np.sort(q * n_r + r)
        gap = int(np.argmax(flat != np.arange(flat.size))) if (flat != np.arange(flat.size)).any() else flat.size
        raise VprError(f"{source}: long-format scores must hold every (query_id, ref_id) pair of {n_q} x {n_r} "
                       f"exactly once, got {q.size} rows; missing (query_id {gap // n_r}, ref_id {gap % n_r}) first")
    out = np.empty(n_q * n_r, dtype=np.float64)
    out[q * n_r + r] = np.asarray(sims, dtype=np.float64)
    return out.reshape(n_q, n_r)
