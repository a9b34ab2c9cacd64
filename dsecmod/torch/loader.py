"""A DataLoader set up for the clip datasets: one OpenCV thread per worker (the workers are the parallelism),
the numpy-stacking collate, persistent workers."""

from __future__ import annotations

import cv2
from torch.utils.data import DataLoader, Dataset, IterableDataset

from dsecmod.torch.collate import collate


def worker_init(_: int) -> None:
    """Each DataLoader worker decodes and resizes with a single OpenCV thread (PyTorch already sets one torch
    thread in workers): N workers use N cores, not N x cores."""
    cv2.setNumThreads(1)


def make_loader(dataset: Dataset | IterableDataset, batch_size: int, workers: int = 2, **kwargs: object
                ) -> DataLoader:
    """A DataLoader of model batches over a dataset whose transform is `collate.ModelInputs`."""
    return DataLoader(dataset, batch_size=batch_size, num_workers=workers, collate_fn=collate,
                      worker_init_fn=worker_init if workers else None, persistent_workers=workers > 0,
                      **kwargs)  # type: ignore[arg-type]
