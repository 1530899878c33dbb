"""Writing MATLAB .mat files as MATLAB does, for tests: v5 through scipy, v7.3 (HDF5) through h5py."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def save_v5(path: Path, variables: dict) -> Path:
    """A v5 .mat; a dict value becomes a struct (as MATLAB's `GT.GThard = ...; save gt.mat GT`)."""
    import scipy.io

    scipy.io.savemat(path, variables)
    return path


def save_v73(path: Path, variables: dict) -> Path:
    """A v7.3 .mat: an HDF5 file behind MATLAB's 512-byte header; arrays stored column-major
    (transposed), logical arrays as uint8 with MATLAB_class 'logical', structs as groups."""
    import h5py

    def put(group, name: str, value) -> None:  # type: ignore[no-untyped-def]
        if isinstance(value, dict):
            sub = group.create_group(name)
            sub.attrs["MATLAB_class"] = np.bytes_("struct")
            for k, v in value.items():
                put(sub, k, v)
            return
        a = np.asarray(value)
        cls = "logical" if a.dtype == bool else "double"
        ds = group.create_dataset(name, data=(a.astype(np.uint8) if a.dtype == bool else a.astype(np.float64)).T)
        ds.attrs["MATLAB_class"] = np.bytes_(cls)

    with h5py.File(path, "w", userblock_size=512) as fh:
        for name, value in variables.items():
            put(fh, name, value)
    text = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."
    header = text.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02" + b"IM"
    with open(path, "r+b") as fh:
        fh.write(header)
    return path
