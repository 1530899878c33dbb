"""Describing many image files on every core, with progress on stderr (vpr_analytics/progress.py)."""

from __future__ import annotations

import multiprocessing
import multiprocessing.context
import os
from collections.abc import Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, ThreadPoolExecutor
from pathlib import Path

import numpy as np

from ..limits import MAX_PIXELS
from ..progress import Progress
from .base import Extractor, read_image

CHUNK = 16  # images per task


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _context() -> multiprocessing.context.BaseContext:
    """Workers started by a fresh server process: forking a process that runs threads
    (BLAS, an HTTP server, a test runner) can deadlock the children."""
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


def _init_worker() -> None:
    """One thread per library inside a worker process: the processes already use every core."""
    import cv2

    cv2.setNumThreads(1)


def _describe_chunk(extractor: Extractor, paths: Sequence[Path], max_pixels: int = MAX_PIXELS) -> np.ndarray:
    images = [read_image(p, colour=extractor.colour, max_pixels=max_pixels) for p in paths]
    return extractor.describe(images)


def describe_files(extractor: Extractor, paths: Sequence[Path], *, workers: int | None = None,
                   progress: bool = True, label: str = "", max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """N x D float32 descriptors of `paths` (in order); VprError naming the first unreadable file
    (or the first over `max_pixels`)."""
    workers = workers or default_workers()
    chunks = [list(paths[i:i + CHUNK]) for i in range(0, len(paths), CHUNK)]
    bar = Progress(len(paths), f"{label or extractor.name}: describing", enabled=progress)
    ok = False
    try:
        if workers == 1 or len(chunks) == 1:
            parts = []
            for chunk in chunks:
                parts.append(_describe_chunk(extractor, chunk, max_pixels))
                bar.update(len(chunk))
            ok = True
            return _stack(parts)
        pool: Executor = (ThreadPoolExecutor(workers) if extractor.pool == "thread"
                          else ProcessPoolExecutor(workers, mp_context=_context(), initializer=_init_worker))
        with pool:
            futures = [pool.submit(_describe_chunk, extractor, chunk, max_pixels) for chunk in chunks]
            parts = []
            try:
                for fut, chunk in zip(futures, chunks, strict=True):
                    parts.append(fut.result())
                    bar.update(len(chunk))
            except BaseException:
                for f in futures:
                    f.cancel()
                raise
        ok = True
        return _stack(parts)
    finally:
        bar.close(ok=ok)


def _stack(parts: list[np.ndarray]) -> np.ndarray:
    return parts[0] if len(parts) == 1 else np.concatenate(parts)
