"""AlexNet conv3 + Gaussian random projection (thesis; Sünderhauf et al. 2015), cosine similarity.

Needs the optional extra `pip install 'vpr-analytics[torch]'` and AlexNet weights as a
local file (`--weights FILE`: a torchvision `alexnet` state_dict, keys `features.N.*`,
read with `torch.load(weights_only=True)`, which runs no code). Real results need the
published ImageNet weights; `weights = "random"` builds a randomly initialised network
(seeded) for tests of shapes and determinism only.

The colour image is resized to 224 x 224, scaled to [0, 1] and normalised by the ImageNet
mean and std; the ReLU'd conv3 activations (384 x 13 x 13 = 64,896 values) are projected
to `dim` values by a Gaussian matrix N(0, 1/dim) drawn from `seed`, generated in slices so
it never sits whole in memory.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from ..errors import VprError
from .base import Extractor

IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)
CONV3_SIZE = 384 * 13 * 13
PROJECTION_SLICE = 4096  # rows of the projection matrix generated at a time


def _torch() -> Any:
    try:
        import torch
    except ImportError:
        raise VprError("technique alexnet_conv3 needs PyTorch, an optional extra: pip install 'vpr-analytics[torch]'") from None
    return torch


class AlexnetConv3Extractor(Extractor):
    name = "alexnet_conv3"
    colour = True
    pool = "thread"  # torch releases the GIL and runs its own threads
    defaults: ClassVar[dict[str, Any]] = {"weights": "", "dim": 4096, "seed": 0, "size": 224}

    def check_params(self) -> None:
        p = self.params
        if not p["weights"]:
            raise VprError("technique alexnet_conv3 needs AlexNet weights: --weights FILE (a torchvision alexnet "
                           "state_dict); weights=random only for tests")
        if p["weights"] != "random" and not Path(p["weights"]).is_file():
            raise VprError(f"technique alexnet_conv3: weights file {p['weights']} not found")
        if p["dim"] < 1:
            raise VprError(f"technique alexnet_conv3: dim must be positive, got {p['dim']}")
        self._net: Any = None

    def __getstate__(self) -> dict[str, Any]:
        return {**self.__dict__, "_net": None}  # workers rebuild the network

    def network(self) -> Any:
        if self._net is None:
            self._net = build_conv3(self.params["weights"], self.params["seed"])
        return self._net

    def describe_image(self, image: np.ndarray) -> np.ndarray:
        return self.describe([image])[0]

    def describe(self, images: Any) -> np.ndarray:
        import cv2

        torch = _torch()
        size = self.params["size"]
        batch = []
        for im in images:
            rgb = cv2.cvtColor(cv2.resize(im, (size, size)), cv2.COLOR_BGR2RGB).astype(np.float32) / 255
            batch.append(((rgb - IMAGENET_MEAN) / IMAGENET_STD).transpose(2, 0, 1))
        if not batch:
            raise VprError("technique alexnet_conv3: no images to describe")
        with torch.no_grad():
            act = self.network()(torch.from_numpy(np.stack(batch))).reshape(len(batch), -1).numpy()
        return gaussian_projection(act.astype(np.float32), self.params["dim"], self.params["seed"])

    def describe_file(self, path: Path) -> np.ndarray:
        from .base import read_image

        return self.describe([read_image(path, colour=True)])[0]


def build_conv3(weights: str, seed: int) -> Any:
    """AlexNet's layers up to the ReLU after conv3 (torchvision layout), with the given weights."""
    torch = _torch()
    nn = torch.nn
    torch.manual_seed(seed)
    layers = nn.Sequential(
        nn.Conv2d(3, 64, kernel_size=11, stride=4, padding=2), nn.ReLU(inplace=True), nn.MaxPool2d(3, 2),
        nn.Conv2d(64, 192, kernel_size=5, padding=2), nn.ReLU(inplace=True), nn.MaxPool2d(3, 2),
        nn.Conv2d(192, 384, kernel_size=3, padding=1), nn.ReLU(inplace=True),
    )
    if weights != "random":
        try:
            state = torch.load(weights, map_location="cpu", weights_only=True)
        except Exception as exc:  # torch raises many types for a bad file
            raise VprError(f"{weights}: not a readable PyTorch state_dict ({type(exc).__name__}: {exc})") from None
        state = state.get("state_dict", state) if isinstance(state, dict) else state
        wanted = {k: v for k, v in state.items() if k.startswith("features.") and int(k.split(".")[1]) <= 7}
        try:
            layers.load_state_dict({k.removeprefix("features."): v for k, v in wanted.items()})
        except RuntimeError as exc:
            raise VprError(f"{weights}: not AlexNet weights with keys features.0/3/6.weight|bias ({exc})") from None
    return layers.eval()


def gaussian_projection(x: np.ndarray, dim: int, seed: int) -> np.ndarray:
    """x @ P with P ~ N(0, 1/dim) of shape (x.shape[1], dim), P drawn in row slices from `seed`."""
    out = np.zeros((x.shape[0], dim), dtype=np.float64)
    for i, start in enumerate(range(0, x.shape[1], PROJECTION_SLICE)):
        stop = min(x.shape[1], start + PROJECTION_SLICE)
        rng = np.random.default_rng([seed, i])
        p = rng.standard_normal((stop - start, dim), dtype=np.float32) / np.float32(np.sqrt(dim))
        out += x[:, start:stop] @ p
    return out.astype(np.float32)
