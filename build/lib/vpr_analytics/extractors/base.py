"""The extractor interface: images -> descriptors -> a Q x R similarity matrix.

An extractor is a small picklable object (it travels to worker processes): a `name`, its
`params` (defaults overridden by keyword arguments, each checked), `describe_image` for
one image as read by `read_image`, and `similarity` between two stacks of descriptors
(larger is more similar). Descriptors are flat float32 vectors of a fixed length.
"""

from __future__ import annotations

import hashlib
import json
from abc import ABC, abstractmethod
from collections.abc import Iterable
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ..errors import VprError

# elements of the largest temporary a block of a similarity computation may allocate
BLOCK_ELEMENTS = 1 << 25


class Extractor(ABC):
    """Base class of every technique that turns images into similarities."""

    name: ClassVar[str]
    version: ClassVar[int] = 1  # bump when descriptors change, so cached ones are recomputed
    colour: ClassVar[bool] = False  # read images in colour (BGR, as OpenCV does) or grey
    pool: ClassVar[str] = "process"  # "process" (numpy/OpenCV code) or "thread" (releases the GIL)
    defaults: ClassVar[dict[str, Any]] = {}

    def __init__(self, **params: Any):
        unknown = sorted(set(params) - set(self.defaults))
        if unknown:
            raise VprError(f"technique {self.name}: unknown parameter(s) {unknown} "
                           f"(known: {', '.join(sorted(self.defaults)) or 'none'})")
        self.params: dict[str, Any] = {k: _coerce(self.name, k, v, self.defaults[k])
                                       for k, v in {**self.defaults, **params}.items()}
        self.check_params()

    def check_params(self) -> None:
        """Raise VprError when a combination of parameters cannot work (none by default)."""
        return None

    @property
    def params_hash(self) -> str:
        """Changes whenever the descriptors would: name, version and parameters."""
        text = json.dumps({"name": self.name, "version": self.version, "params": self.params},
                          sort_keys=True, default=str)
        return hashlib.sha1(text.encode()).hexdigest()[:16]

    def describe_params(self) -> str:
        return ", ".join(f"{k}={v}" for k, v in sorted(self.params.items()))

    @abstractmethod
    def describe_image(self, image: np.ndarray) -> np.ndarray:
        """The descriptor (1-D float32) of one image as `read_image` returns it."""

    def describe(self, images: Iterable[np.ndarray]) -> np.ndarray:
        """Descriptors of several images, stacked as an N x D float32 array."""
        rows = [np.asarray(self.describe_image(im), dtype=np.float32).reshape(-1) for im in images]
        if not rows:
            raise VprError(f"technique {self.name}: no images to describe")
        return np.stack(rows)

    def describe_file(self, path: Path) -> np.ndarray:
        return np.asarray(self.describe_image(read_image(path, colour=self.colour)), dtype=np.float32).reshape(-1)

    def similarity(self, q_desc: np.ndarray, r_desc: np.ndarray) -> np.ndarray:
        """Q x R float32 similarities; cosine of the descriptors unless overridden."""
        return cosine_similarity(q_desc, r_desc)


def _coerce(technique: str, key: str, value: Any, default: Any) -> Any:
    """`value` in the type of the parameter's default (CLI and TOML values arrive as text/numbers)."""
    if default is None or value is None:
        return value
    kind = type(default)
    try:
        if kind is bool and isinstance(value, str):
            if value.lower() not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError(value)
            return value.lower() in ("true", "1", "yes")
        if kind is int and isinstance(value, float) and not value.is_integer():
            raise ValueError(value)
        return kind(value)
    except (TypeError, ValueError):
        raise VprError(f"technique {technique}: parameter {key} must be {kind.__name__}, got {value!r}") from None


def read_image(path: Path | str, *, colour: bool) -> np.ndarray:
    """The image at `path` as uint8 (BGR if `colour`, else grey); VprError naming the file if unreadable."""
    import cv2

    path = Path(path)
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise VprError(f"{path}: cannot read the image file ({exc.strerror or exc})") from None
    image = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if image is None:
        raise VprError(f"{path}: not a readable image (corrupt, empty or an unsupported format)")
    if not colour:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return image


def cosine_similarity(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Cosine similarity of every row of `q` with every row of `r`, in row blocks (0 for a zero vector)."""
    qn = _unit_rows(q)
    rn = _unit_rows(r)
    out = np.empty((qn.shape[0], rn.shape[0]), dtype=np.float32)
    step = max(1, BLOCK_ELEMENTS // max(1, rn.shape[0]))
    for start in range(0, qn.shape[0], step):
        np.matmul(qn[start:start + step], rn.T, out=out[start:start + step])
    return out


def _unit_rows(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=np.float32)
    norms = np.sqrt(np.einsum("ij,ij->i", x, x, dtype=np.float64)).astype(np.float32)
    norms[norms == 0] = 1.0
    return x / norms[:, None]
