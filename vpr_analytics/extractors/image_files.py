"""Reading image files with bounded memory and one-line errors.

An image's width and height come from its header before anything is decoded (PNG's IHDR,
JPEG's start-of-frame, parsed here; other formats through Pillow's lazy open), so an
image over `--max-pixels` (50 megapixels by default) is refused without allocating it.
Decoding is OpenCV's; what libpng, libjpeg or OpenCV print on the process's stderr is
captured and becomes part of the one `Error: <file>: <problem>` line instead.
"""

from __future__ import annotations

import contextlib
import os
import struct
import sys
import tempfile
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO

import numpy as np

from ..errors import VprError
from ..limits import MAX_PIXELS

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
# JPEG start-of-frame markers (baseline, progressive, lossless, ...): not DHT C4, JPG C8, DAC CC
JPEG_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}
_STDERR_LOCK = threading.Lock()  # fd 2 is process-wide: one capture at a time


def _png_size(fh: IO[bytes], path: Path) -> tuple[int, int]:
    head = fh.read(16)  # after the signature: chunk length, b"IHDR", width, height
    if len(head) < 16 or head[4:8] != b"IHDR":
        raise VprError(f"{path}: not a readable image (a PNG without its IHDR header)")
    width, height = struct.unpack(">II", head[8:16])
    return width, height


def _jpeg_size(fh: IO[bytes], path: Path) -> tuple[int, int]:
    """Walk the markers up to the first start-of-frame (at most the file's length)."""
    while True:
        byte = fh.read(1)
        if not byte:
            raise VprError(f"{path}: not a readable image (a JPEG that ends before its frame header)")
        if byte != b"\xff":  # bytes between segments (libjpeg skips them): find the next marker
            block = fh.read(1 << 16)
            at = block.find(b"\xff")
            if at < 0 and len(block) < 1 << 16:
                raise VprError(f"{path}: not a readable image (a JPEG that ends before its frame header)")
            fh.seek((at + 1 if at >= 0 else len(block)) - len(block), os.SEEK_CUR)
            if at < 0:
                continue
        marker = fh.read(1)
        while marker == b"\xff":  # fill bytes
            marker = fh.read(1)
        if not marker:
            raise VprError(f"{path}: not a readable image (a JPEG that ends before its frame header)")
        m = marker[0]
        if m == 0xD8 or m == 0x01 or 0xD0 <= m <= 0xD7:  # SOI, TEM, RSTn: no length
            continue
        if m in (0xD9, 0xDA):
            raise VprError(f"{path}: not a readable image (a JPEG without a frame header before its scan data)")
        raw = fh.read(2)
        if len(raw) < 2 or struct.unpack(">H", raw)[0] < 2:
            raise VprError(f"{path}: not a readable image (a JPEG with a corrupt marker segment)")
        length = struct.unpack(">H", raw)[0]
        if m in JPEG_SOF:
            frame = fh.read(5)
            if len(frame) < 5:
                raise VprError(f"{path}: not a readable image (a JPEG whose frame header is truncated)")
            height, width = struct.unpack(">HH", frame[1:5])
            return width, height
        fh.seek(length - 2, os.SEEK_CUR)


def _other_size(path: Path) -> tuple[int, int]:
    """Pillow's lazy open reads the header only; its own bomb check is ours to make."""
    import warnings

    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - Pillow comes with scikit-image
        raise VprError(f"{path}: cannot read the dimensions of this image format before decoding it; "
                       "use PNG or JPEG") from None
    Image.MAX_IMAGE_PIXELS = None  # the --max-pixels check below replaces Pillow's
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            with Image.open(path) as im:
                width, height = im.size
    except Exception as exc:  # Pillow on hostile bytes: UnidentifiedImageError, SyntaxError, struct.error, ...
        raise VprError(f"{path}: not a readable image ({_first_line(exc)})") from None
    return int(width), int(height)


def image_size(path: Path | str) -> tuple[int, int]:
    """(width, height) from the file's header, without decoding it."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            magic = fh.read(8)
            if magic == PNG_SIGNATURE:
                return _png_size(fh, path)
            if magic[:2] == b"\xff\xd8":
                fh.seek(2)
                return _jpeg_size(fh, path)
    except OSError as exc:
        raise VprError(f"{path}: cannot read the image file ({exc.strerror or exc})") from None
    if not magic:
        raise VprError(f"{path}: not a readable image (empty file)")
    return _other_size(path)


def check_size(path: Path | str, width: int, height: int, max_pixels: int) -> None:
    if width * height > max_pixels:
        raise VprError(f"{path}: {width} x {height} = {width * height} pixels exceeds --max-pixels ({max_pixels})")
    if width < 1 or height < 1:
        raise VprError(f"{path}: not a readable image (its header says {width} x {height})")


def check_image_sizes(paths: Sequence[Path], max_pixels: int = MAX_PIXELS) -> None:
    """Every image's dimensions from its header, refused over `max_pixels` (before any is decoded)."""
    for path in paths:
        check_size(path, *image_size(path), max_pixels)


@contextlib.contextmanager
def captured_stderr() -> Iterator[list[str]]:
    """fd 2 sent to a temporary file while C libraries run; the lines they wrote are yielded after."""
    lines: list[str] = []
    with _STDERR_LOCK:
        try:
            sys.stderr.flush()
            saved = os.dup(2)
        except (OSError, ValueError, AttributeError):  # no usable stderr: nothing to protect
            yield lines
            return
        with tempfile.TemporaryFile() as tmp:
            os.dup2(tmp.fileno(), 2)
            try:
                yield lines
            finally:
                os.dup2(saved, 2)
                os.close(saved)
                tmp.seek(0)
                lines.extend(t.strip() for t in tmp.read(1 << 16).decode("utf-8", "replace").splitlines() if t.strip())


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    if "error: " in text:  # OpenCV: "OpenCV(4.x) /path/file.cpp:77: error: (-215:...) ... in function ..."
        text = text.split("error: ", 1)[1]
    lines = text.splitlines()
    first = lines[0] if lines else type(exc).__name__
    return first if first.isprintable() else repr(first)


def read_image(path: Path | str, *, colour: bool, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """The image at `path` as uint8 (BGR if `colour`, else grey), refused over `max_pixels`.

    Any problem is one VprError naming the file; decoders' messages are part of it, never
    printed on their own.
    """
    import cv2

    path = Path(path)
    width, height = image_size(path)
    check_size(path, width, height, max_pixels)
    try:
        data = np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise VprError(f"{path}: cannot read the image file ({exc.strerror or exc})") from None
    with captured_stderr() as noise:
        try:
            image = cv2.imdecode(data, cv2.IMREAD_COLOR)
            failure = None
        except Exception as exc:  # cv2.error: OpenCV's own limits and decoder failures
            image, failure = None, _first_line(exc)
    if image is None:
        said = failure or (noise[0] if noise else "corrupt, truncated or an unsupported format")
        raise VprError(f"{path}: not a readable image ({said if said.isprintable() else repr(said)})")
    if image.shape[0] * image.shape[1] > max_pixels:  # a header that lied about the size
        check_size(path, image.shape[1], image.shape[0], max_pixels)
    if not colour:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return image
