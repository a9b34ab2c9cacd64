"""Clips -> the model's batch (docs/model.md): `ModelInputs` turns one Clip into numpy arrays (in DataLoader
workers: resample/augment into uint8 RGB and event levels, encode targets), `collate` only stacks them into
tensors. The float normalisation is the network's first step, on its device (`model.inputs.InputNormalisation`).

Targets (MOC's rule): the tracks with a box in all K frames, and by default only those moving in all K frames
(the release's tubes hold moving boxes only: static objects are not targets). A track in only some frames is no
target; its pixels stay in the input, unlabelled, as the release's tubes leave them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import default_collate

from dsecmod.errors import DsecmodError
from dsecmod.labels.taxonomy import load_taxonomy
from dsecmod.model.config import ModelConfig
from dsecmod.model.targets import encode_targets
from dsecmod.torch.augment import AugmentConfig, augment, resize
from dsecmod.torch.clips import Clip, ClipBase

DEFAULT_WINDOWS = ("exposure", "exposure2x", "interval")  # shortest to longest, the model's window order


def class_indices(classes: tuple[str, ...], taxonomy: str) -> np.ndarray:
    """Class names -> indices of the model's taxonomy: all 0 for a one-class taxonomy ('moving')."""
    known = load_taxonomy(taxonomy).classes
    if len(known) == 1:
        return np.zeros(len(classes), np.int64)
    unknown = sorted(set(classes) - set(known))
    if unknown:
        raise DsecmodError(
            f"classes {unknown} are not in the model's taxonomy '{taxonomy}' ({', '.join(known)})",
            fix="train with taxonomy: moving, or export labels in the model's taxonomy",
        )
    return np.array([known.index(c) for c in classes], np.int64)


def target_tracks(clip: ClipBase, moving_only: bool = True) -> np.ndarray:
    """(n,) bool: the tracks that are targets (in all K frames; moving in all of them when `moving_only`)."""
    keep: np.ndarray = np.all(clip.present, axis=1)
    return keep & clip.moving.all(axis=1) if moving_only else keep


def rgb_tensor(rgb: np.ndarray) -> np.ndarray:
    """(K, H, W, 3) uint8 -> (K, 3, H, W) uint8, a transposed view: the batch's stack into shared memory is then
    the one copy."""
    return rgb.transpose(0, 3, 1, 2)


def event_tensor(events: dict[str, np.ndarray], windows: tuple[str, ...]) -> np.ndarray:
    """{window: (K, C, H, W) uint8 event levels} -> (K, W_n, C, H, W) uint8 in the model's window order."""
    missing = [w for w in windows if w not in events]
    if missing:
        raise DsecmodError(
            f"windows {missing} are not in the clip ({', '.join(events)})",
            fix="pass windows= among the exported ones, shortest to longest",
        )
    return np.stack([events[w] for w in windows], axis=1)


@dataclass(frozen=True)
class ModelInputs:
    """A dataset transform: Clip (+ its generator) -> the numpy arrays of one batch row. With `augment`, a random
    view/flip/jitter; without, the whole frame resized to the model input (always resampled into an InputClip,
    also at the input size: that is where event counts become event levels)."""

    config: ModelConfig
    augment: AugmentConfig | None = None
    windows: tuple[str, ...] = DEFAULT_WINDOWS
    moving_only: bool = True

    def __call__(self, clip: Clip, rng: np.random.Generator | None = None) -> dict[str, np.ndarray]:
        size = self.config.input_size
        resampled = (
            augment(clip, size, self.augment, rng)
            if self.augment is not None and rng is not None
            else resize(clip, size)
        )
        if resampled.K != self.config.K:
            raise DsecmodError(
                f"clips of {resampled.K} frames, the model takes K = {self.config.K}",
                fix="export shards with --clip equal to the model's K",
            )
        channels = {e.shape[1] for e in resampled.event_levels.values()}
        if channels != {self.config.event_channels}:
            raise DsecmodError(
                f"{clip.meta.representation} windows of {sorted(channels)} channels, the model "
                f"takes event_channels = {self.config.event_channels}",
                fix="set the model config's event_channels to the representation's channels",
            )
        keep = target_tracks(resampled, self.moving_only)
        classes = class_indices(tuple(c for c, k in zip(resampled.classes, keep) if k), self.config.taxonomy)
        return {
            "rgb": rgb_tensor(resampled.rgb),
            "events": event_tensor(resampled.event_levels, self.windows),
            **encode_targets(resampled.boxes[keep].astype(np.float64), classes, self.config),
        }


def collate(samples: list[dict[str, np.ndarray]]) -> dict[str, torch.Tensor]:
    """Stack ModelInputs rows into the batch dict (the DataLoader's collate_fn). PyTorch's default_collate: in a
    worker it stacks straight into shared memory, saving the copy a tensor gets when it is sent to the trainer."""
    batch: dict[str, torch.Tensor] = default_collate(samples)
    return batch


def collate_clips(clips: list[Clip], config: ModelConfig, moving_only: bool = True) -> dict[str, torch.Tensor]:
    """Clips (any size) -> the model's batch, without augmentation."""
    inputs = ModelInputs(config, moving_only=moving_only)
    return collate([inputs(c) for c in clips])
