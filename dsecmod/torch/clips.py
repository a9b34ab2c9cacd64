"""The clip records: `Clip`, what both datasets yield (the K frames of one sample as read: RGB, event counts),
and `InputClip`, what resampling to the model input makes of it (`augment.geometric`: RGB and event levels at
the input size). Both carry the objects as a track table (boxes per track and frame), built from the shard
sample's labels and meta (`shardformat.records`). Two records, so that a reader of `event_counts` or `event_levels`
knows which it holds."""

from __future__ import annotations

import zlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from dsecmod.shardformat.records import ClipLabels, ClipMeta


@dataclass(frozen=True)
class ClipBase:
    """K consecutive frames of one sequence, with its objects as tracks.

    `boxes[i, k]` is track i's x1, y1, x2, y2 in frame k (pixels of this clip's frame), NaN where track i has no
    box in frame k; `moving[i, k]` its moving flag there (False where absent)."""

    key: str  # <sequence>/<key frame:06d>, the shard sample key
    rgb: np.ndarray  # (K, H, W, 3) uint8, RGB
    boxes: np.ndarray  # (n, K, 4) float32, NaN where absent
    classes: tuple[str, ...]  # (n,) class names of the manifest's taxonomy
    track_ids: np.ndarray  # (n,) int64; -1 for a box without a track (then alone in its row)
    moving: np.ndarray  # (n, K) bool
    meta: ClipMeta  # the clip's frames' meta.json (sequence, frames, t_us, illumination, windows ...)

    @property
    def K(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def size(self) -> tuple[int, int]:
        """(H, W) of the frames."""
        return int(self.rgb.shape[1]), int(self.rgb.shape[2])

    @property
    def present(self) -> np.ndarray:
        """(n, K) bool: track i has a box in frame k."""
        present: np.ndarray = ~np.isnan(self.boxes[..., 0])
        return present


@dataclass(frozen=True)
class Clip(ClipBase):
    """A clip as read from shards or converted sequences."""

    event_counts: dict[str, np.ndarray]  # window -> (K, C, H, W) as converted: uint8 counts (polarity_histogram)


@dataclass(frozen=True)
class InputClip(ClipBase):
    """A clip resampled to the model input (`augment.geometric`), frames and boxes in input pixels."""

    event_levels: dict[str, np.ndarray]  # window -> (K, C, h, w) uint8 event levels (model.inputs.EVENT_LEVELS)


def make_clip(
    key: str, rgb: np.ndarray, event_counts: dict[str, np.ndarray], labels: ClipLabels, meta: ClipMeta
) -> Clip:
    """A Clip from its (K, H, W, 3) RGB, window tensors and the labels and meta of `shardformat.sample.clip_labels`
    / `sample_meta` (or of a shard's clip, `shardformat.reader.iter_clips`)."""
    k = len(rgb)
    rows: dict[object, int] = {}
    entries: list[tuple[int, int, list[float], str, int, bool]] = []  # row, frame, box, class, track, moving
    for frame in range(k):
        here = labels.per_frame[frame]
        for i, track in enumerate(here.track_ids.tolist()):
            row_key = track if track >= 0 else ("untracked", frame, i)
            row = rows.setdefault(row_key, len(rows))
            entries.append((row, frame, here.boxes[i].tolist(), here.classes[i], int(track), bool(here.moving[i])))
    n = len(rows)
    boxes = np.full((n, k, 4), np.nan, np.float32)
    moving = np.zeros((n, k), bool)
    classes = [""] * n
    track_ids = np.zeros(n, np.int64)
    for row, frame, box, name, track, is_moving in entries:
        boxes[row, frame], moving[row, frame], classes[row], track_ids[row] = box, is_moving, name, track
    return Clip(
        key=key,
        rgb=rgb,
        boxes=boxes,
        classes=tuple(classes),
        track_ids=track_ids,
        moving=moving,
        meta=meta,
        event_counts=event_counts,
    )


def sample_rng(seed: int, epoch: int, key: str) -> np.random.Generator:
    """The augmentation generator of one sample in one epoch: the same whatever the worker, rank or dataset."""
    return np.random.default_rng([seed, epoch, zlib.crc32(key.encode())])


Transform = Callable[[Clip, np.random.Generator], Any]  # what the datasets apply to each clip, with its generator
