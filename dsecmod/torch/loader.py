"""A DataLoader set up for the clip datasets: one OpenCV thread per worker (the workers are the parallelism),
freed buffers kept for reuse in each worker, the numpy-stacking collate, persistent workers."""

from __future__ import annotations

import ctypes
import sys
from collections.abc import Iterator
from typing import Any

import cv2
from torch.utils.data import DataLoader, Dataset

from dsecmod.errors import DsecmodError
from dsecmod.torch.collate import collate

M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters
KEEP_BYTES = 256 << 20


def worker_init(_: int) -> None:
    """Each DataLoader worker decodes and resizes with a single OpenCV thread (PyTorch already sets one torch
    thread in workers): N workers use N cores, not N x cores. It also keeps freed memory (`keep_freed_memory`)."""
    cv2.setNumThreads(1)
    keep_freed_memory()


def keep_freed_memory() -> bool:
    """Make glibc keep freed buffers of up to 256 MB in the heap for reuse instead of handing them back to the
    kernel: a worker allocates and frees megabytes a clip, and each fresh page costs a fault when next written
    (~5 % of the loader's throughput, bench_loader.py). Only in worker processes (a process-wide setting); a no-op
    where the C library is not glibc. Whether it was applied."""
    mallopt = getattr(ctypes.CDLL(None), "mallopt", None) if sys.platform.startswith("linux") else None
    return mallopt is not None and all(
        mallopt(param, value) == 1
        for param, value in ((M_MMAP_THRESHOLD, KEEP_BYTES), (M_TRIM_THRESHOLD, 2 * KEEP_BYTES))
    )


class ClipLoader(DataLoader[Any]):
    """A DataLoader whose workers' DsecmodErrors reach the caller as the worker raised them (one line naming the
    file and the fix), not as PyTorch's re-raise, which puts the worker's traceback into the message."""

    def __iter__(self) -> Iterator[Any]:  # type: ignore[override]
        try:
            yield from super().__iter__()
        except DsecmodError as exc:
            if "DataLoader worker" not in exc.problem:
                raise
            raise worker_error(exc.problem) from None


def worker_error(message: str) -> DsecmodError:
    """The DsecmodError a worker raised, from PyTorch's message (its last line is `...DsecmodError: <error>`)."""
    line = message.strip().splitlines()[-1].partition("DsecmodError: ")[2] or message.strip().splitlines()[-1]
    problem, _, fix = line.partition(". Fix: ")
    return DsecmodError(problem.rstrip("."), None, fix or None)


def make_loader(dataset: Dataset[Any], batch_size: int, workers: int = 2, **kwargs: Any) -> ClipLoader:
    """A DataLoader of model batches over a dataset whose transform is `collate.ModelInputs`."""
    return ClipLoader(
        dataset,
        batch_size=batch_size,
        num_workers=workers,
        collate_fn=collate,
        worker_init_fn=worker_init if workers else None,
        persistent_workers=workers > 0,
        **kwargs,
    )
