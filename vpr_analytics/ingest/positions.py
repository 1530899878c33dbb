"""Image positions (metres, e.g. UTM east / north) and the GT of a radius (docs/methods.md §11).

A positions source is one of:
- a CSV with columns `x,y` (one row per image, in image order) or `name,x,y` (matched to
  the images by file name when the ingest knows them, else taken in row order); a header
  may name the columns (x / east / easting / utm_east, y / north / northing / utm_north,
  name / file / filename / image / path); without one, two columns are x,y and three
  with a non-numeric first column are name,x,y;
- a list of file names, one per line, in the VPR-methods-evaluation style
  `.../@<utm_east>@<utm_north>@...@.jpg`: the first two numeric fields after the first `@`
  of the file name;
- a folder of images (.jpg, .jpeg, .png, searched recursively, sorted by path), read for
  their names only, parsed as above.

GT(q) = the refs whose squared distance to q is <= radius squared (inclusive), found with
scipy.spatial.cKDTree and checked with exactly the arithmetic of the SQL radius sweep.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from ..errors import VprError
from ..settings.ingest import DEFAULT_RADIUS as DEFAULT_RADIUS
from .ground_truth import GroundTruth

SIDES = ("query", "ref")
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")
X_NAMES = ("x", "east", "easting", "utm_east", "utm_easting")
Y_NAMES = ("y", "north", "northing", "utm_north", "utm_northing")
NAME_NAMES = ("name", "file", "filename", "file_name", "image", "path")


@dataclass
class Positions:
    """x, y of each image of one side, in image order, with their names when known."""

    side: str
    x: np.ndarray  # float64
    y: np.ndarray
    names: list[str] | None
    source: str

    def __len__(self) -> int:
        return int(self.x.size)


def _float(text: str) -> float | None:
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def utm_from_name(name: str, source: Path | str) -> tuple[float, float]:
    """(east, north): the first two numeric fields after the first `@` of the file name."""
    base = name.replace("\\", "/").rsplit("/", 1)[-1]
    fields = base.split("@")[1:]
    numbers = [v for v in (_float(f) for f in fields if f.strip()) if v is not None][:2]
    if len(numbers) < 2:
        shown = name if name.isprintable() else repr(name)
        raise VprError(f"{source}: file name {shown!r} does not hold positions in the VPR-methods-evaluation "
                       "style @utm_east@utm_north@... (two numbers after the first @)")
    return numbers[0], numbers[1]


def names_in_folder(folder: Path, suffixes: Sequence[str] = IMAGE_SUFFIXES) -> list[str]:
    """Image file names under `folder` (recursive), relative to it, sorted by path."""
    found = sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix.lower() in suffixes)
    return [p.relative_to(folder).as_posix() for p in found]


def read_name_list(path: Path) -> list[str]:
    """One file name per line (blank lines skipped), as VPR-methods-evaluation's *_images_paths.txt."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise VprError(f"{path}: cannot read the list of file names ({exc})") from None
    names = [line.strip() for line in text.splitlines() if line.strip()]
    if not names:
        raise VprError(f"{path}: the list of file names is empty")
    return names


def from_names(names: list[str], side: str, source: Path | str) -> Positions:
    xy = [utm_from_name(n, source) for n in names]
    return Positions(side, np.array([p[0] for p in xy], np.float64), np.array([p[1] for p in xy], np.float64),
                     list(names), str(source))


def read_positions(path: Path | str, side: str) -> Positions:
    """The positions of one side from a CSV, a list of file names or a folder of images."""
    path = Path(path)
    if not path.exists():
        raise VprError(f"{path}: no such file or folder (positions of the {side} images)")
    if path.is_dir():
        names = names_in_folder(path)
        if not names:
            raise VprError(f"{path}: no {', '.join(IMAGE_SUFFIXES)} images to read positions from")
        return from_names(names, side, path)
    if path.suffix.lower() == ".csv":
        return _read_csv(path, side)
    return from_names(read_name_list(path), side, path)


def _read_csv(path: Path, side: str) -> Positions:
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            sample = fh.read(4096)
            fh.seek(0)
            delimiter = next((d for d in (",", ";", "\t") if d in sample.splitlines()[0]), ",") if sample.strip() else ","
            rows = [[c.strip() for c in row] for row in csv.reader(fh, delimiter=delimiter) if any(c.strip() for c in row)]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise VprError(f"{path}: not a readable CSV of positions ({exc})") from None
    if not rows:
        raise VprError(f"{path}: the positions CSV is empty")
    head = [c.lower() for c in rows[0]]
    named = {c: i for i, c in enumerate(head)}
    xi = next((named[c] for c in X_NAMES if c in named), None)
    yi = next((named[c] for c in Y_NAMES if c in named), None)
    ni = next((named[c] for c in NAME_NAMES if c in named), None)
    if xi is not None or yi is not None:
        if xi is None or yi is None:
            raise VprError(f"{path}: the header names {'x' if xi is not None else 'y'} but not "
                           f"{'y' if xi is not None else 'x'} (columns: {', '.join(rows[0])})")
        body = rows[1:]
    elif any(_float(c) is None for c in rows[0][-2:]):
        raise VprError(f"{path}: the header ({', '.join(rows[0])}) names no x and y columns "
                       f"(x: {'/'.join(X_NAMES)}; y: {'/'.join(Y_NAMES)})")
    else:
        body = rows
        width = len(rows[0])
        if width == 2:
            xi, yi, ni = 0, 1, None
        elif width == 3 and _float(rows[0][0]) is None:
            xi, yi, ni = 1, 2, 0
        else:
            raise VprError(f"{path}: {width} columns without a header; expected x,y or name,x,y "
                           "(or a header naming the columns)")
    if not body:
        raise VprError(f"{path}: the positions CSV has a header but no rows")
    xs, ys, names = [], [], []
    for line, row in enumerate(body, start=len(rows) - len(body) + 1):
        need = max(i for i in (xi, yi, ni) if i is not None)
        if len(row) <= need:
            raise VprError(f"{path}: line {line} has {len(row)} field(s), expected at least {need + 1}")
        x, y = _float(row[xi]), _float(row[yi])
        if x is None or y is None:
            raise VprError(f"{path}: line {line}: x and y must be finite numbers, got {row[xi]!r}, {row[yi]!r}")
        xs.append(x)
        ys.append(y)
        if ni is not None:
            names.append(row[ni])
    return Positions(side, np.array(xs, np.float64), np.array(ys, np.float64), names if ni is not None else None,
                     str(path))


def align(pos: Positions, n_images: int, image_names: list[str] | None = None) -> Positions:
    """`pos` in the ingest's image order: matched by name when both have names, else by row order."""
    where = f"{pos.source} ({pos.side} positions)"
    if image_names is None or pos.names is None:
        if len(pos) != n_images:
            raise VprError(f"{where}: {len(pos)} positions but {n_images} {pos.side} images")
        return pos
    index = _name_index(pos.names, where)
    order = []
    for name in image_names:
        i = index.get(name)
        if i is None:
            i = index.get(_base(name))
        if i is None:
            raise VprError(f"{where}: no position for {pos.side} image {name!r} (matched by file name)")
        order.append(i)
    if len(set(order)) != len(order):
        raise VprError(f"{where}: two {pos.side} images match the same position row (file names repeat)")
    take = np.asarray(order, dtype=np.int64)
    return Positions(pos.side, pos.x[take], pos.y[take], list(image_names), pos.source)


def _base(name: str) -> str:
    return name.replace("\\", "/").rsplit("/", 1)[-1]


def _name_index(names: list[str], where: str) -> dict[str, int]:
    """Full name -> row, and base name -> row for base names that occur once."""
    out: dict[str, int] = {}
    for i, n in enumerate(names):
        if n in out:
            raise VprError(f"{where}: file name {n!r} appears more than once")
        out[n] = i
    bases: dict[str, list[int]] = {}
    for i, n in enumerate(names):
        bases.setdefault(_base(n), []).append(i)
    for b, rows in bases.items():
        if len(rows) == 1 and b not in out:
            out[b] = rows[0]
    return out


def gt_from_positions(queries: Positions, refs: Positions, radius: float) -> GroundTruth:
    """GT(q) = refs with (xq - xr)^2 + (yq - yr)^2 <= radius^2, via scipy.spatial.cKDTree."""
    from scipy.spatial import cKDTree

    if not math.isfinite(radius) or radius < 0:
        raise VprError(f"--radius must be a finite distance >= 0 (metres), got {radius}")
    ref_xy = np.column_stack([refs.x, refs.y])
    query_xy = np.column_stack([queries.x, queries.y])
    # the tree finds candidates with a hair of slack; the exact test below is the SQL sweep's
    reach = radius * (1 + 1e-9) + 1e-9
    found = cKDTree(ref_xy).query_ball_point(query_xy, r=reach)
    qs, rs = [], []
    limit = radius * radius
    for q, cand in enumerate(found):
        if not cand:
            continue
        c = np.asarray(cand, dtype=np.int64)
        dx = queries.x[q] - refs.x[c]
        dy = queries.y[q] - refs.y[c]
        keep = c[dx * dx + dy * dy <= limit]
        qs.append(np.full(keep.size, q, np.int64))
        rs.append(keep)
    q_ids = np.concatenate(qs) if qs else np.zeros(0, np.int64)
    r_ids = np.concatenate(rs) if rs else np.zeros(0, np.int64)
    return GroundTruth.from_pairs(q_ids, r_ids, len(queries), len(refs), kind="positions",
                                  source=f"positions within {radius:g} m ({queries.source} | {refs.source})")


def positions_table(dataset: str, queries: Positions, refs: Positions) -> pa.Table:
    """Rows of the lake's `positions` table for both sides."""
    sides: list[str] = []
    ids: list[np.ndarray] = []
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    names: list[str | None] = []
    for pos in (queries, refs):
        n = len(pos)
        sides += [pos.side] * n
        ids.append(np.arange(n, dtype=np.int32))
        xs.append(pos.x)
        ys.append(pos.y)
        names += list(pos.names) if pos.names is not None else [None] * n
    return pa.table({
        "dataset": pa.array([dataset] * len(sides), pa.string()),
        "side": pa.array(sides, pa.string()),
        "image_id": pa.array(np.concatenate(ids), pa.int32()),
        "x": pa.array(np.concatenate(xs), pa.float64()),
        "y": pa.array(np.concatenate(ys), pa.float64()),
        "name": pa.array(names, pa.string()),
    })
