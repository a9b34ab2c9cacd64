"""Collate: the batch of docs/model.md (shapes, uint8 inputs), targets that decode back to the boxes, the target
rule (tracks in all K frames, moving only by default) and the class mapping."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from dsecmod.errors import DsecmodError
from dsecmod.model.config import load_model_config, load_train_config
from dsecmod.model.decode import decode
from dsecmod.model.inputs import quantise_events
from dsecmod.model.registry import build_model
from dsecmod.model.train import make_optimizer, train_step
from dsecmod.torch.augment import AugmentConfig, View, resample_counts, resize
from dsecmod.torch.collate import ModelInputs, class_indices, collate, collate_clips, target_tracks
from dsecmod.torch.converted import ConvertedClips
from dsecmod.torch.loader import make_loader
from dsecmod.torch.shards import ShardDataset

CONFIG = load_model_config("small")


@pytest.fixture(scope="module")
def clips(converted_root: Path) -> list:
    dataset = ConvertedClips(converted_root, "synthetic", part="train")
    return [dataset[i] for i in range(0, len(dataset), 4)]


def test_batch_matches_the_model_convention(shards: Path) -> None:
    loader = make_loader(
        ShardDataset(shards, "train", transform=ModelInputs(CONFIG, AugmentConfig()), shuffle=True),
        batch_size=3,
        workers=2,
    )
    batch = next(iter(loader))
    h, w = CONFIG.input_size
    expected = {
        "rgb": ((3, 3, 3, h, w), torch.uint8),
        "events": ((3, 3, 3, 2, h, w), torch.uint8),
        "hm": ((3, 1, h // 4, w // 4), torch.float32),
        "mov": ((3, CONFIG.max_objects, 6), torch.float32),
        "wh": ((3, CONFIG.max_objects, 6), torch.float32),
        "index": ((3, CONFIG.max_objects), torch.int64),
        "mask": ((3, CONFIG.max_objects), torch.float32),
    }
    assert {k: (tuple(v.shape), v.dtype) for k, v in batch.items()} == expected
    assert int(batch["events"].max()) > 0 and int(batch["rgb"].max()) > int(batch["rgb"].min())
    assert all(v.is_contiguous() for v in batch.values())
    assert float(batch["mask"].sum()) > 0 and float(batch["hm"].max()) == 1.0


def test_inputs_are_the_resized_clip_as_uint8(clips: list) -> None:
    row = ModelInputs(CONFIG)(clips[0])
    small = resize(clips[0], CONFIG.input_size)
    np.testing.assert_array_equal(row["rgb"], small.rgb.transpose(0, 3, 1, 2))
    whole = View.whole(clips[0].size)
    for i, window in enumerate(("exposure", "exposure2x", "interval")):
        levels = quantise_events(resample_counts(clips[0].event_counts[window], whole, CONFIG.input_size))
        np.testing.assert_array_equal(row["events"][:, i], levels)
        assert row["events"][:, i].dtype == np.uint8 and levels.max() > 0


def test_targets_decode_back_to_the_boxes(clips: list) -> None:
    batch = collate_clips(clips, CONFIG)
    eps = 1e-6
    cells = batch["hm"].shape[2] * batch["hm"].shape[3]

    def dense(values: torch.Tensor) -> torch.Tensor:  # (B, N, 2K) at `index` -> (B, 2K, h, w) maps
        out = torch.zeros(values.shape[0], values.shape[2], cells)
        for b in range(values.shape[0]):
            for n in np.flatnonzero(batch["mask"][b].numpy()):
                out[b, :, batch["index"][b, n]] = values[b, n]
        return out.reshape(values.shape[0], values.shape[2], *batch["hm"].shape[2:])

    hm = batch["hm"].clamp(eps, 1 - eps)
    outputs = {"hm": torch.log(hm / (1 - hm)), "mov": dense(batch["mov"]), "wh": dense(batch["wh"])}
    decoded = decode(outputs)
    checked = 0
    for clip, tubelets in zip(clips, decoded):
        small = resize(clip, CONFIG.input_size)
        last = (np.array(CONFIG.output_size[::-1]) - 1) * CONFIG.down_ratio  # encode_targets clips to the grid
        truth = np.clip(small.boxes[target_tracks(small)], 0, np.tile(last, 2)).reshape(-1, 12)
        found = tubelets[tubelets[:, -2] > 0.999, :12]
        assert len(found) == len(truth)
        for box in truth:
            assert np.abs(found - box).max(axis=1).min() < 1e-3
            checked += 1
    assert checked > 0


def test_target_rule_and_classes(clips: list) -> None:
    clip = clips[0]
    in_all = clip.present.all(axis=1)
    assert target_tracks(clip, moving_only=False).tolist() == in_all.tolist()
    assert target_tracks(clip).tolist() == (in_all & clip.moving.all(axis=1)).tolist()
    static = replace(clip, moving=np.zeros_like(clip.moving))
    assert float(ModelInputs(CONFIG)(static)["mask"].sum()) == 0
    assert float(ModelInputs(CONFIG, moving_only=False)(static)["mask"].sum()) == in_all.sum() > 0
    paper = load_model_config("small", taxonomy="dsec-mod")
    assert class_indices(("car", "pedestrian"), "dsec-mod").tolist() == [0, 4]
    assert class_indices(("car", "pedestrian"), "moving").tolist() == [0, 0]
    row = ModelInputs(paper, moving_only=False)(clip)
    names = [c for c, k in zip(clip.classes, in_all) if k]
    assert row["hm"].shape[0] == 8 and all(row["hm"][class_indices(tuple(names), "dsec-mod")].max(axis=(1, 2)) == 1)
    with pytest.raises(DsecmodError, match="not in the model's taxonomy"):
        class_indices(("tram",), "dsec-mod")
    with pytest.raises(DsecmodError, match="K = 5"):
        ModelInputs(load_model_config("small", K=5))(clip)
    with pytest.raises(DsecmodError, match="polarity_histogram windows of \\[2\\] channels.*event_channels = 3"):
        ModelInputs(replace(CONFIG, event_channels=3))(clip)


def test_a_batch_trains(shards: Path) -> None:
    config = load_model_config("cpu-fast")
    loader = DataLoader(
        ShardDataset(shards, "test", transform=ModelInputs(config, AugmentConfig())), batch_size=2, collate_fn=collate
    )
    model = build_model("renet", config)
    losses = train_step(model, next(iter(loader)), make_optimizer(model, load_train_config("cpu-fast")))
    assert np.isfinite(losses["loss"]) and losses["loss"] > 0


def test_workers_keep_freed_memory() -> None:
    import platform
    import subprocess
    import sys

    # in a fresh process: the setting is process-wide, and a worker is where make_loader applies it
    code = "from dsecmod.torch.loader import keep_freed_memory; print(keep_freed_memory())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == str(sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc")
