"""Clip augmentation with an explicit generator, identical on every frame and stream of a clip: a view window
(crop, or expand past the borders when it is larger than the frame) resampled to the model input size, a
horizontal flip, and photometric jitter of the RGB only. Boxes follow the geometry; a track whose box leaves the
output in any frame is dropped from every frame.

Resampling reads the uint8 frames as they are (no float copy of the 640x480 input): RGB bilinear as MOC's
pipeline does (cv2 INTER_LINEAR, 6x faster than the area filter; the expanded border takes the RGB mean colour, as
MOC's expand), event counts with `resample_counts`, which keeps counts:
each source pixel's count is shared among the output pixels it overlaps, by area, into float32, so the events of
the view all stay (an area average rounded to uint8 would drop isolated events at a 2.2x downscale)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numba
import numpy as np

from dsecmod.model.inputs import RGB_MEAN, InputTransform
from dsecmod.torch.clips import Clip

FILL_RGB = tuple(round(255 * m) for m in RGB_MEAN)  # the expanded border (MOC's expand fills with the mean)
MIN_VISIBLE = 0.25  # a box keeping less of its area inside the output leaves the clip


@dataclass(frozen=True)
class AugmentConfig:
    """Probabilities and ranges; `zoom` is the view window's size relative to the frame (< 1 crops, > 1 expands)."""

    flip: float = 0.5
    zoom: tuple[float, float] = (0.6, 1.5)
    jitter: float = 0.5  # the probability of each photometric change
    brightness: float = 32.0  # +- grey levels
    contrast: tuple[float, float] = (0.5, 1.5)
    saturation: tuple[float, float] = (0.5, 1.5)
    hue: float = 9.0  # +- OpenCV hue units (2 degrees each)


@dataclass(frozen=True)
class View:
    """The rectangle of the clip's frame (pixels; may extend past the borders) that becomes the output."""

    x0: float
    y0: float
    width: float
    height: float

    @classmethod
    def whole(cls, size: tuple[int, int]) -> View:
        return cls(0.0, 0.0, float(size[1]), float(size[0]))

    def transform(self, out_hw: tuple[int, int]) -> InputTransform:
        sx, sy = out_hw[1] / self.width, out_hw[0] / self.height
        return InputTransform(sx, sy, -self.x0 * sx, -self.y0 * sy)


def random_view(size: tuple[int, int], zoom: tuple[float, float], rng: np.random.Generator) -> View:
    """A window of the frame's aspect, `zoom` times its size, placed uniformly (inside the frame when smaller,
    containing it when larger), on whole pixels: the RGB crop is then exact, as the boxes' transform."""
    h, w = size
    z = float(rng.uniform(*zoom))
    width, height = float(round(w * z)), float(round(h * z))
    return View(float(round(rng.uniform(0, w - width) if z < 1 else rng.uniform(w - width, 0))),
                float(round(rng.uniform(0, h - height) if z < 1 else rng.uniform(h - height, 0))), width, height)


def _intersection(view: View, size: tuple[int, int], out_hw: tuple[int, int]) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The frame part inside the view (integer source rows/cols) and where it lands in the output."""
    h, w = size
    t = view.transform(out_hw)
    sx0, sy0 = max(0, math.floor(view.x0)), max(0, math.floor(view.y0))
    sx1, sy1 = min(w, math.ceil(view.x0 + view.width)), min(h, math.ceil(view.y0 + view.height))
    ox0, oy0 = round(sx0 * t.scale_x + t.offset_x), round(sy0 * t.scale_y + t.offset_y)
    ox1, oy1 = round(sx1 * t.scale_x + t.offset_x), round(sy1 * t.scale_y + t.offset_y)
    return (sy0, sy1, sx0, sx1), (max(0, oy0), min(out_hw[0], oy1), max(0, ox0), min(out_hw[1], ox1))


def resample_rgb(rgb: np.ndarray, view: View, out_hw: tuple[int, int], flip: bool = False) -> np.ndarray:
    """(K, H, W, 3) uint8 -> (K, oh, ow, 3) uint8 of the view (mirrored when `flip`), bilinear, border in the
    mean colour."""
    (sy0, sy1, sx0, sx1), (oy0, oy1, ox0, ox1) = _intersection(view, rgb.shape[1:3], out_hw)
    out = np.empty((rgb.shape[0], *out_hw, 3), np.uint8)
    out[:] = FILL_RGB
    if oy1 > oy0 and ox1 > ox0:
        for k in range(rgb.shape[0]):
            out[k, oy0:oy1, ox0:ox1] = cv2.resize(rgb[k, sy0:sy1, sx0:sx1], (ox1 - ox0, oy1 - oy0),
                                                  interpolation=cv2.INTER_LINEAR)
            if flip:
                out[k] = cv2.flip(out[k], 1)
    return out


def _spread(n_in: int, start: float, scale: float, n_out: int) -> tuple[np.ndarray, np.ndarray]:
    """Per source pixel i (covering output [(i - start) * scale, (i + 1 - start) * scale)): the output pixels it
    overlaps and the fraction of it in each, (n_in, taps) each (fraction 0 for an unused tap or one outside)."""
    a = (np.arange(n_in) - start) * scale
    first = np.floor(a).astype(np.int64)
    j = first[:, None] + np.arange(math.ceil(scale) + 1)[None, :]
    fraction = (np.minimum(a[:, None] + scale, j + 1) - np.maximum(a[:, None], j)) / scale
    fraction[(j < 0) | (j >= n_out) | (fraction < 0)] = 0
    return np.clip(j, 0, n_out - 1), fraction.astype(np.float32)


@numba.njit(cache=True, nogil=True)
def _scatter_counts(src, y_idx, y_frac, x_idx, x_frac, out):  # pragma: no cover - compiled
    """out[p, oy, ox] += src[p, y, x] * its fractions in (oy, ox): each source row's non-zero pixels are spread
    along x into a row buffer, which is then added to the output rows the source row overlaps."""
    planes, h, w = src.shape
    row = np.zeros(out.shape[2], np.float32)
    for p in range(planes):
        for y in range(h):
            row[:] = 0
            empty = True
            for x in range(w):
                v = src[p, y, x]
                if v != 0:
                    empty = False
                    for tx in range(x_idx.shape[1]):
                        row[x_idx[x, tx]] += v * x_frac[x, tx]
            if empty:
                continue
            for ty in range(y_idx.shape[1]):
                fy = y_frac[y, ty]
                if fy != 0:
                    target = out[p, y_idx[y, ty]]
                    for j in range(row.shape[0]):
                        target[j] += fy * row[j]


def resample_counts(counts: np.ndarray, view: View, out_hw: tuple[int, int], flip: bool = False) -> np.ndarray:
    """(..., H, W) event counts -> (..., oh, ow) float32 counts of the view (their sum is the view's), mirrored
    when `flip`; outside the frame is 0."""
    lead, (h, w) = counts.shape[:-2], counts.shape[-2:]
    t = view.transform(out_hw)
    ys = _spread(h, view.y0, t.scale_y, out_hw[0])
    x_idx, x_frac = _spread(w, view.x0, t.scale_x, out_hw[1])
    xs = (out_hw[1] - 1 - x_idx if flip else x_idx), x_frac
    out = np.zeros((int(np.prod(lead)), *out_hw), np.float32)
    _scatter_counts(np.ascontiguousarray(counts).reshape(-1, h, w), *ys, *xs, out)
    return out.reshape(*lead, *out_hw)


def transform_boxes(boxes: np.ndarray, view: View, out_hw: tuple[int, int], flip: bool) -> np.ndarray:
    """(n, K, 4) boxes of the frame -> output pixels (NaN stays NaN), unclipped."""
    out = view.transform(out_hw).to_input(boxes.astype(np.float64))
    if flip:
        out = np.stack([out_hw[1] - out[..., 2], out[..., 1], out_hw[1] - out[..., 0], out[..., 3]], axis=-1)
    return out


def clip_boxes(boxes: np.ndarray, out_hw: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Boxes clipped to the output, and per track whether it stays (in every frame it has a box, at least
    MIN_VISIBLE of its area and a pixel of width and height inside)."""
    h, w = out_hw
    clipped = np.clip(boxes, 0, [w, h, w, h])
    area = (boxes[..., 2] - boxes[..., 0]) * (boxes[..., 3] - boxes[..., 1])
    cw, ch = clipped[..., 2] - clipped[..., 0], clipped[..., 3] - clipped[..., 1]
    visible = (cw >= 1) & (ch >= 1) & (cw * ch >= MIN_VISIBLE * area)
    keep = np.where(np.isnan(boxes[..., 0]), True, visible).all(axis=1)
    return clipped, keep


def geometric(clip: Clip, view: View, out_hw: tuple[int, int], flip: bool = False) -> Clip:
    """The clip seen through `view` at `out_hw`, mirrored when `flip`; tracks leaving the output dropped."""
    rgb = resample_rgb(clip.rgb, view, out_hw, flip)
    events = {name: resample_counts(e, view, out_hw, flip) for name, e in clip.events.items()}
    boxes, keep = clip_boxes(transform_boxes(clip.boxes, view, out_hw, flip), out_hw)
    return replace(clip, rgb=rgb, events=events, boxes=boxes[keep].astype(np.float32),
                   classes=tuple(c for c, k in zip(clip.classes, keep) if k), track_ids=clip.track_ids[keep],
                   moving=clip.moving[keep])


def resize(clip: Clip, out_hw: tuple[int, int]) -> Clip:
    """The whole frame resized to the model input (evaluation: no augmentation)."""
    return geometric(clip, View.whole(clip.size), out_hw)


def jitter_rgb(rgb: np.ndarray, config: AugmentConfig, rng: np.random.Generator) -> np.ndarray:
    """Brightness, contrast, saturation and hue changes (each with probability `config.jitter`), the same for all
    K frames of (K, h, w, 3) uint8 RGB."""
    draws = rng.random(4) < config.jitter
    alpha = float(rng.uniform(*config.contrast)) if draws[1] else 1.0
    beta = float(rng.uniform(-config.brightness, config.brightness)) if draws[0] else 0.0
    saturation = float(rng.uniform(*config.saturation)) if draws[2] else 1.0
    hue = int(round(rng.uniform(-config.hue, config.hue))) if draws[3] else 0
    lut = np.clip(alpha * (np.arange(256) - 128.0) + 128.0 + beta, 0, 255).astype(np.uint8)
    out = np.empty_like(rgb)
    for k, frame in enumerate(rgb):
        frame = cv2.LUT(frame, lut)
        if saturation != 1.0:
            grey = cv2.cvtColor(cv2.cvtColor(frame, cv2.COLOR_RGB2GRAY), cv2.COLOR_GRAY2RGB)
            frame = cv2.addWeighted(frame, saturation, grey, 1.0 - saturation, 0.0)
        if hue:
            hsv = cv2.cvtColor(frame, cv2.COLOR_RGB2HSV)
            hsv[..., 0] = ((hsv[..., 0].astype(np.int16) + hue) % 180).astype(np.uint8)
            frame = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
        out[k] = frame
    return out


def augment(clip: Clip, out_hw: tuple[int, int], config: AugmentConfig, rng: np.random.Generator) -> Clip:
    """A random view and flip, resampled to `out_hw`, then RGB jitter: one draw for the whole clip."""
    view = random_view(clip.size, config.zoom, rng)
    flipped = geometric(clip, view, out_hw, flip=bool(rng.random() < config.flip))
    return replace(flipped, rgb=jitter_rgb(flipped.rgb, config, rng))
