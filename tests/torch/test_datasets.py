"""dsecmod.torch datasets: shards split over ranks x workers cover every sample once, seeded order, the map-style
converted dataset equals the shards, bad input is a DsecmodError."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from torch.utils.data import DataLoader

from dsecmod.errors import DsecmodError
from dsecmod.shardformat.manifest import load_manifest
from dsecmod.shardformat.reader import iter_clips
from dsecmod.torch.clips import Clip
from dsecmod.torch.converted import ConvertedClips
from dsecmod.torch.shards import ShardDataset


def keys_of(dataset: ShardDataset, workers: int) -> list[str]:
    loader = DataLoader(dataset, batch_size=None, num_workers=workers, collate_fn=lambda c: c.key)
    return list(loader)


def test_ranks_and_workers_cover_every_sample_once(shards: Path) -> None:
    manifest = load_manifest(shards)
    assert len(manifest.splits["train"].shards) >= 4
    seen = [k for rank in range(2) for k in keys_of(ShardDataset(shards, "train", rank=rank, world_size=2), 2)]
    assert len(seen) == manifest.splits["train"].samples == len(set(seen))
    assert {k.partition("/")[0] for k in seen} == {"synth_day"}
    single = [c.key for c in ShardDataset(shards, "train")]
    assert sorted(seen) == sorted(single) and single == sorted(single)


def test_same_seed_same_order(shards: Path) -> None:
    def order(seed: int, epoch: int) -> list[str]:
        dataset = ShardDataset(shards, "train", shuffle=True, buffer=8, seed=seed)
        dataset.set_epoch(epoch)
        return [c.key for c in dataset]

    first = order(3, 0)
    assert first == order(3, 0)
    assert first != order(3, 1) and sorted(first) == sorted(order(3, 1))
    assert first != sorted(first)


def test_each_iteration_is_the_next_epoch_also_in_persistent_workers(shards: Path) -> None:
    """A persistent worker keeps its copy of the dataset, which a set_epoch in the main process cannot reach: the
    epoch advances with every iteration instead, so one loader gives epochs 0, 1, 2 as fresh loaders would."""

    def dataset(epoch: int = 0) -> ShardDataset:
        ds = ShardDataset(shards, "train", shuffle=True, buffer=8, seed=5)
        ds.set_epoch(epoch)
        return ds

    def loader(ds: ShardDataset, persistent: bool) -> DataLoader:
        return DataLoader(ds, batch_size=None, num_workers=2, collate_fn=lambda c: c.key, persistent_workers=persistent)

    persistent = loader(dataset(), True)
    epochs = [list(persistent) for _ in range(3)]
    assert epochs == [list(loader(dataset(e), False)) for e in range(3)]
    assert epochs[0] != epochs[1] != epochs[2] and sorted(epochs[0]) == sorted(epochs[2])
    in_process = dataset(1)
    assert [c.key for c in in_process] == [c.key for c in dataset(1)] and in_process.epoch == 2


def test_converted_clips_equal_the_shards(shards: Path, converted_root: Path) -> None:
    converted = ConvertedClips(converted_root, "synthetic")
    from_shards = {c.key: c for split in ("train", "test") for c in ShardDataset(shards, split)}
    assert len(converted) == len(from_shards)
    for i in range(len(converted)):
        a = converted[i]
        b = from_shards[a.key]
        assert isinstance(a, Clip) and a.rgb.shape == (3, 480, 640, 3) and a.rgb.dtype == np.uint8
        np.testing.assert_array_equal(a.rgb, b.rgb)
        assert sorted(a.event_counts) == sorted(b.event_counts)
        for w in a.event_counts:
            np.testing.assert_array_equal(a.event_counts[w], b.event_counts[w])
        np.testing.assert_array_equal(a.boxes, b.boxes)
        np.testing.assert_array_equal(a.track_ids, b.track_ids)
        np.testing.assert_array_equal(a.moving, b.moving)
        assert a.classes == b.classes and a.meta == b.meta
    test_part = ConvertedClips(converted_root, "synthetic", part="test")
    assert {test_part[i].key.partition("/")[0] for i in range(len(test_part))} == {"synth_night"}


def test_clip_tracks_follow_labels(converted_root: Path) -> None:
    dataset = ConvertedClips(converted_root, "synthetic", part="train")
    clip = dataset[0]
    from dsecmod.converted import ConvertedSequence
    from dsecmod.labels.canonical import read_labels_or_empty

    seq = ConvertedSequence.open(converted_root / "synth_day")
    table, _ = read_labels_or_empty(seq.folder)
    for k, frame in enumerate(clip.meta.frames):
        rows = table[table["frame"] == frame]
        assert int(clip.present[:, k].sum()) == len(rows)
        for r in rows:
            i = int(np.flatnonzero(clip.track_ids == r["track_id"])[0])
            np.testing.assert_allclose(clip.boxes[i, k], [r["x1"], r["y1"], r["x2"], r["y2"]], atol=0.01)
            assert clip.moving[i, k] == bool(r["moving"]) and clip.classes[i] == r["class"]


def test_bad_input_is_an_error(shards: Path, tmp_path: Path) -> None:
    with pytest.raises(DsecmodError, match="index.json"):
        ShardDataset(tmp_path, "train")
    with pytest.raises(DsecmodError, match="split 'val' is not in this export"):
        ShardDataset(shards, "val")


def test_converted_clips_in_workers(converted_root: Path) -> None:
    dataset = ConvertedClips(converted_root, "synthetic", part="test", stride=2)
    dataset[0]  # events.h5 opened in this process first: the workers must open their own
    loader = DataLoader(dataset, batch_size=None, num_workers=2, collate_fn=lambda c: c.key)
    assert list(loader) == [dataset[i].key for i in range(len(dataset))]
    assert [int(k[-6:]) for k in loader][:3] == [0, 2, 4]


def test_clips_of_a_block_are_views_of_one_decoded_array(converted_root: Path, tmp_path: Path) -> None:
    """Each frame is decoded once: consecutive clips of a shard share their frames' memory, read-only."""
    from dsecmod.export.shards import ShardOptions, export_shards

    export_shards(converted_root / "synth_night", tmp_path, ShardOptions(split="synthetic"), progress=False)
    dataset = ShardDataset(tmp_path, "test")
    first, second = list(iter_clips(dataset.shards[0].path, dataset.layout))[:2]
    assert int(second.key[-6:]) == int(first.key[-6:]) + 1
    assert np.shares_memory(first.rgb[1], second.rgb[0]) and not first.rgb.flags.writeable
    for w in first.events:
        assert np.shares_memory(first.events[w][1], second.events[w][0])
