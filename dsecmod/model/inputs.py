"""The model's input convention (docs/model.md): how RGB frames and event counts become network tensors, and the
resize between the 640x480 event frame and the network input.

The batch carries uint8 (4x less to build, stack, share between processes and copy to the GPU than float32); the
network turns it into float32 on its own device (`InputNormalisation`, the first step of
`MocNet.frame_features`):
- RGB: uint8 levels 0..255, then /255 and the mean/std of RENet (dsec-mod.md), channels R, G, B.
- Events: per-pixel counts (the uint8 polarity histograms of the converted data, saturating at 255) as
  log1p(count) / log1p(255) in [0, 1]: one event already gives 0.125, so sparse windows stay visible, and the
  saturated value maps to 1 without a tuned clip. The batch carries this value x 255, rounded: the uint8 event
  level of `quantise_events`; the network divides by 255.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np
import torch
from torch import nn

RGB_MEAN = (0.408, 0.447, 0.470)
RGB_STD = (0.289, 0.274, 0.278)
EVENT_COUNT_MAX = 255
EVENT_LEVEL_STEPS = 256  # the level table's resolution: 1/256 of an event (a power of 2: exact in float32)


def normalise_rgb(rgb: np.ndarray) -> np.ndarray:
    """uint8 (..., 3, H, W) RGB -> float32, /255 then per-channel (x - mean) / std."""
    shape = (3, 1, 1)
    mean = np.array(RGB_MEAN, np.float32).reshape(shape)
    std = np.array(RGB_STD, np.float32).reshape(shape)
    return (rgb.astype(np.float32) / 255.0 - mean) / std


def normalise_events(counts: np.ndarray) -> np.ndarray:
    """Event counts (any shape, >= 0) -> float32 log1p(min(count, 255)) / log1p(255) in [0, 1]."""
    clipped = np.minimum(counts.astype(np.float32), EVENT_COUNT_MAX)
    return np.log1p(clipped) / np.float32(math.log1p(EVENT_COUNT_MAX))


def event_level_table() -> np.ndarray:
    """uint8 level of the count i / EVENT_LEVEL_STEPS, i = 0 .. 255 * EVENT_LEVEL_STEPS: round(255 x
    `normalise_events`). Integer counts get their exact level; a fraction of an event (a resampled count) is
    floored to 1/256 first (within one level of the exact value)."""
    counts = np.arange(EVENT_COUNT_MAX * EVENT_LEVEL_STEPS + 1) / EVENT_LEVEL_STEPS
    return cast(np.ndarray, np.round(255 * normalise_events(counts)).astype(np.uint8))


EVENT_LEVELS = event_level_table()


def quantise_events(counts: np.ndarray) -> np.ndarray:
    """Event counts (any shape, >= 0, e.g. the float32 of a resampling) -> uint8 event levels (EVENT_LEVELS)."""
    index = (np.asarray(counts, np.float32) * np.float32(EVENT_LEVEL_STEPS)).astype(np.int64)
    return EVENT_LEVELS[np.minimum(index, len(EVENT_LEVELS) - 1)]


class InputNormalisation(nn.Module):
    """The batch's uint8 RGB (..., 3, H, W) and uint8 event levels -> the network's float32 (`normalise_rgb`,
    `normalise_events`), on the model's device; float tensors are taken as already normalised and pass unchanged.
    The constants are non-persistent buffers: they follow `.to(device)` and are not in the state dict."""

    rgb_shift: torch.Tensor
    rgb_scale: torch.Tensor

    def __init__(self) -> None:
        super().__init__()
        self.register_buffer("rgb_shift", torch.tensor([255 * m for m in RGB_MEAN]).reshape(3, 1, 1), persistent=False)
        self.register_buffer(
            "rgb_scale", torch.tensor([1 / (255 * s) for s in RGB_STD]).reshape(3, 1, 1), persistent=False
        )

    def forward(
        self, rgb: torch.Tensor | None, events: torch.Tensor | None
    ) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        if rgb is not None and rgb.dtype == torch.uint8:
            rgb = (rgb.float() - self.rgb_shift) * self.rgb_scale
        if events is not None and events.dtype == torch.uint8:
            events = events.float() / 255
        return rgb, events


@dataclass(frozen=True)
class InputTransform:
    """input = original * scale + offset, per axis: maps boxes between the data's frame and the network input."""

    scale_x: float
    scale_y: float
    offset_x: float = 0.0
    offset_y: float = 0.0

    @classmethod
    def resize(cls, original_hw: tuple[int, int], input_hw: tuple[int, int]) -> InputTransform:
        """A plain resize of the whole frame (e.g. 480x640 -> 288x288)."""
        return cls(input_hw[1] / original_hw[1], input_hw[0] / original_hw[0])

    def to_input(self, boxes: np.ndarray) -> np.ndarray:
        """(..., 4) x1, y1, x2, y2 in the original frame -> network input pixels."""
        scaled: np.ndarray = boxes * self.scales() + self.offsets()
        return scaled

    def to_original(self, boxes: np.ndarray) -> np.ndarray:
        original: np.ndarray = (boxes - self.offsets()) / self.scales()
        return original

    def scales(self) -> np.ndarray:
        return np.array([self.scale_x, self.scale_y, self.scale_x, self.scale_y], np.float64)

    def offsets(self) -> np.ndarray:
        return np.array([self.offset_x, self.offset_y, self.offset_x, self.offset_y], np.float64)
