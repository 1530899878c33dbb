"""The lake's `descriptors` table: image descriptors kept so matching again does not extract again.

A cached descriptor is reused only when the image file has the same name, size and
modification time and the extractor the same name, version and parameters (its
`params_hash`); anything else is described again.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from ..lake import Lake, partition_path
from ..schema import schema
from ..verify import verify_file

SIDES = ("query", "ref")


@dataclass(frozen=True)
class ImageFile:
    side: str
    image_id: int
    path: Path
    name: str  # relative to the side's folder
    size: int
    mtime_ns: int

    @classmethod
    def of(cls, side: str, image_id: int, path: Path, folder: Path) -> ImageFile:
        st = path.stat()
        return cls(side, image_id, path, path.relative_to(folder).as_posix(), st.st_size, st.st_mtime_ns)


def read_cached(lake: Lake, dataset: str, technique: str, params_hash: str,
                files: list[ImageFile]) -> dict[tuple[str, int], np.ndarray]:
    """(side, image_id) -> cached descriptor, for the files whose cache entry is still valid."""
    folder = partition_path(schema("descriptors"), {"dataset": dataset, "technique": technique})
    manifest = lake.manifest()  # the committed files only, each verified against its hash
    parts = [rel for rel in manifest.table_files("descriptors") if Path(rel).parent == folder]
    if not parts:
        return {}
    for rel in parts:
        verify_file(lake.root, rel, manifest.files[rel])
    table = pa.concat_tables([pq.read_table(lake.root / rel) for rel in parts])
    table = table.filter(pc.equal(table["params_hash"], params_hash))
    if not table.num_rows:
        return {}
    wanted = {(f.side, f.name): f for f in files}
    sides = table["side"].to_pylist()
    names = table["image_name"].to_pylist()
    sizes = table["file_size"].to_pylist()
    mtimes = table["file_mtime_ns"].to_pylist()
    vectors = _float32_rows(table["descriptor"])
    out: dict[tuple[str, int], np.ndarray] = {}
    for i, (side, name, size, mtime) in enumerate(zip(sides, names, sizes, mtimes, strict=True)):
        f = wanted.get((side, name))
        if f is not None and f.size == size and f.mtime_ns == mtime:
            out[(f.side, f.image_id)] = vectors[i]
    return out


def _float32_rows(column: pa.ChunkedArray) -> list[np.ndarray]:
    """Each binary value as a float32 view (no copy of the data)."""
    arr = column.combine_chunks()
    offsets = np.frombuffer(arr.buffers()[1], dtype=np.int32)[arr.offset: arr.offset + len(arr) + 1]
    data = np.frombuffer(arr.buffers()[2], dtype=np.uint8)
    return [data[offsets[i]:offsets[i + 1]].view(np.float32) for i in range(len(arr))]


def descriptors_table(files: list[ImageFile], desc: np.ndarray, params_hash: str) -> pa.Table:
    """The file columns of the `descriptors` table for `files` (row i described by desc[i])."""
    desc = np.ascontiguousarray(desc, dtype="<f4")
    n, d = desc.shape
    offsets = np.arange(n + 1, dtype=np.int64) * (d * 4)
    if offsets[-1] >= 2**31:
        raise ValueError("descriptors_table: over 2 GiB of descriptors in one table; write in slices")
    binary = pa.Array.from_buffers(pa.binary(), n, [None, pa.py_buffer(offsets.astype(np.int32)),
                                                    pa.py_buffer(desc.reshape(-1).view(np.uint8))])
    return pa.table({
        "side": pa.array([f.side for f in files], pa.string()),
        "image_id": pa.array([f.image_id for f in files], pa.int32()),
        "image_name": pa.array([f.name for f in files], pa.string()),
        "file_size": pa.array([f.size for f in files], pa.int64()),
        "file_mtime_ns": pa.array([f.mtime_ns for f in files], pa.int64()),
        "params_hash": pa.array([params_hash] * n, pa.string()),
        "descriptor": binary,
    })


def write_cache(lake: Lake, dataset: str,
                entries: dict[str, tuple[list[tuple[list[ImageFile], np.ndarray]], str]], *, wait: bool = True) -> None:
    """Replace the cache partition of each technique by this run's (files, descriptors) slices."""
    with lake.transaction(wait=wait) as tx:
        for technique, (parts, params_hash) in entries.items():
            tx.replace("descriptors", dataset=dataset, technique=technique)
            for files, desc in parts:
                step = max(1, (1 << 30) // max(1, desc.shape[1] * 4))  # under 1 GiB per file
                for start in range(0, len(files), step):
                    table = descriptors_table(files[start:start + step], desc[start:start + step], params_hash)
                    tx.write("descriptors", table, origin=f"descriptors of {technique}",
                             partition={"dataset": dataset, "technique": technique})
