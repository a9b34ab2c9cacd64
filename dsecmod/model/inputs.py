"""The model's input convention (docs/model.md): how RGB frames and event counts become network tensors, and the
resize between the 640x480 event frame and the network input.

RGB: /255, then the mean/std of RENet (dsec-mod.md), channels R, G, B. Events: per-pixel counts (the uint8
polarity histograms of the converted data, saturating at 255) as log1p(count) / log1p(255), in [0, 1]: one event
already gives 0.125, so sparse windows stay visible, and the saturated value maps to 1 without a tuned clip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

RGB_MEAN = (0.408, 0.447, 0.470)
RGB_STD = (0.289, 0.274, 0.278)
EVENT_COUNT_MAX = 255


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
        return boxes * self.scales() + self.offsets()

    def to_original(self, boxes: np.ndarray) -> np.ndarray:
        return (boxes - self.offsets()) / self.scales()

    def scales(self) -> np.ndarray:
        return np.array([self.scale_x, self.scale_y, self.scale_x, self.scale_y], np.float64)

    def offsets(self) -> np.ndarray:
        return np.array([self.offset_x, self.offset_y, self.offset_x, self.offset_y], np.float64)
