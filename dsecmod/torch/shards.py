"""`ShardDataset`: an IterableDataset over one split of a shard export (docs/export.md), its shards split across
DDP ranks and DataLoader workers, optionally shuffled per epoch (shard order + a sample shuffle buffer)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import torch.distributed as dist
from torch.utils.data import IterableDataset, get_worker_info

from dsecmod.errors import DsecmodError
from dsecmod.shardformat.manifest import MANIFEST, ShardEntry, check_shard, load_manifest, shard_entries
from dsecmod.shardformat.reader import ClipArrays, iter_clips
from dsecmod.torch.clips import Clip, Transform, make_clip, sample_rng


def clip_from_arrays(arrays: ClipArrays) -> Clip:
    """A Clip from one clip of a shard (`iter_clips`)."""
    return make_clip(arrays.key, arrays.rgb, arrays.events, arrays.labels, arrays.meta)


def distributed_rank() -> tuple[int, int]:
    """(rank, world size) of torch.distributed when it is initialised, else (0, 1)."""
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


class ShardDataset(IterableDataset[Any]):  # Clips, or what the transform makes of them
    """The samples of split `split` of the export in `folder` as Clips (or `transform(clip, rng)`).

    Reader c of n (n = world size x workers, c = rank x workers + worker id) reads the shards at positions
    c, c + n, c + 2n ... of the epoch's shard order: every sample once per epoch over all readers. With `shuffle`, the
    shard order is permuted by (seed, epoch) and samples pass a shuffle buffer of `buffer` clips. Each sample's
    augmentation generator depends on (seed, epoch, key) only. With `verify` (default) each reader checks a shard
    against index.json's sha256 the first time it reads it, so a shard damaged after the export is an error naming
    it, not training on wrong values. Every iteration advances the epoch by one, in the
    process that iterates: persistent DataLoader workers (`make_loader`'s), which a `set_epoch` in the main process
    cannot reach, move on to a new order and new augmentations each epoch all the same."""

    def __init__(
        self,
        folder: str | Path,
        split: str,
        transform: Transform | None = None,
        shuffle: bool = False,
        buffer: int = 64,
        seed: int = 0,
        rank: int | None = None,
        world_size: int | None = None,
        verify: bool = True,
    ) -> None:
        super().__init__()
        self.folder = Path(folder)
        manifest = load_manifest(self.folder)
        if split not in manifest.splits:
            raise DsecmodError(
                f"split '{split}' is not in this export (it has {', '.join(manifest.splits)})",
                self.folder / MANIFEST,
                "choose one of its splits, or export with that split",
            )
        self.layout = manifest.sample
        self.shards: list[ShardEntry] = [e for e in shard_entries(self.folder, manifest) if e.split == split]
        for entry in self.shards:  # sizes only (a stat each): a cut shard is named here, not in a loader worker
            check_shard(entry, full=False)
        self.transform, self.shuffle, self.buffer, self.seed = transform, shuffle, buffer, seed
        self.rank, self.world_size = rank, world_size
        self.verify = verify  # each shard's sha256 checked when a reader first reads it (~0.4 ms a frame)
        self._verified: set[Path] = set()  # per reader (each DataLoader worker has its copy): checked shards
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """The epoch of the next iteration (as DistributedSampler's; to resume, or before a loader starts its
        workers): it sets the shard order, buffer and augmentation."""
        self.epoch = epoch

    def reader(self) -> tuple[int, int]:
        """(index, count) of this reader among all ranks x workers."""
        rank, world = distributed_rank()
        rank = rank if self.rank is None else self.rank
        world = world if self.world_size is None else self.world_size
        info = get_worker_info()
        worker, workers = (info.id, info.num_workers) if info is not None else (0, 1)
        return rank * workers + worker, world * workers

    def my_shards(self, epoch: int | None = None) -> list[ShardEntry]:
        order = np.arange(len(self.shards))
        if self.shuffle:
            order = np.random.default_rng([self.seed, self.epoch if epoch is None else epoch]).permutation(order)
        index, count = self.reader()
        return [self.shards[i] for i in order[index::count]]

    def clips(self, epoch: int | None = None) -> Iterator[Clip]:
        """This reader's clips in the shard order of `epoch` (default: the next iteration's), untransformed."""
        for entry in self.my_shards(epoch):
            check = self.verify and entry.path not in self._verified
            for arrays in iter_clips(entry.path, self.layout, entry.sha256 if check else None):
                self._verified.add(entry.path)  # the hash is checked before the first clip
                yield clip_from_arrays(arrays)

    def __iter__(self) -> Iterator[Any]:
        epoch, self.epoch = self.epoch, self.epoch + 1
        return self._epoch(epoch)

    def _epoch(self, epoch: int) -> Iterator[Any]:
        """The epoch's items, transformed before the shuffle buffer: a transform's generator depends on the clip's
        key only, so the items and their order are those of shuffling the clips, while the buffer holds model
        inputs (0.56 MB a clip at the sanity config's 128x160 crops) instead of decoded clips (8.3 MB at K = 3)."""
        items: Iterator[Any] = self.clips(epoch)
        if self.transform is not None:
            transform = self.transform
            items = (transform(clip, sample_rng(self.seed, epoch, clip.key)) for clip in items)
        if self.shuffle:
            items = shuffle_buffer(items, self.buffer, np.random.default_rng([self.seed, epoch, *self.reader()]))
        yield from items


T = TypeVar("T")


def shuffle_buffer(items: Iterator[T], size: int, rng: np.random.Generator) -> Iterator[T]:
    """Items in a random order drawn from a buffer of `size` (WebDataset's shuffle)."""
    buffer: list[T] = []
    for item in items:
        buffer.append(item)
        if len(buffer) >= size:
            yield buffer.pop(int(rng.integers(len(buffer))))
    while buffer:
        yield buffer.pop(int(rng.integers(len(buffer))))
