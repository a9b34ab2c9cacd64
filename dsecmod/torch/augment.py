"""Clip augmentation with an explicit generator, identical on every frame and stream of a clip: a view window
(crop, or expand past the borders when it is larger than the frame) resampled to the model input size, a
horizontal flip, and photometric jitter of the RGB only. Boxes follow the geometry; a track whose box leaves the
output in any frame is dropped from every frame.

View, resize and flip are one affine map, applied in one pass per plane on the uint8 frames as read (no float
copy of the 640x480 input): RGB by cv2.warpAffine, bilinear as MOC's pipeline (the expanded border takes the RGB
mean colour, as MOC's expand); events by `resample_events`, which keeps counts: each source pixel's count is
shared among the output pixels it overlaps, by area (an isolated event stays, where an area average rounded to
uint8 would drop it at the 2.2x downscale), and the counts become the model's uint8 event levels
(`inputs.quantise_events`) in the same pass."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import cv2
import numpy as np

from dsecmod.events.representations import representation_class
from dsecmod.geometry.corners import stack_corners
from dsecmod.jit import njit
from dsecmod.model.inputs import EVENT_LEVEL_STEPS, EVENT_LEVELS, RGB_MEAN, InputTransform
from dsecmod.torch.clips import Clip, InputClip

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
    return View(
        float(round(rng.uniform(0, w - width) if z < 1 else rng.uniform(w - width, 0))),
        float(round(rng.uniform(0, h - height) if z < 1 else rng.uniform(h - height, 0))),
        width,
        height,
    )


def view_matrix(view: View, out_hw: tuple[int, int], flip: bool) -> np.ndarray:
    """The 2x3 affine map frame pixel -> output pixel of the view (mirrored when `flip`), pixel centres at
    +0.5 as cv2.resize: cv2.warpAffine with it crops or expands, resizes and flips in one pass."""
    t = view.transform(out_hw)
    sx = -t.scale_x if flip else t.scale_x
    ox = out_hw[1] - 1 - (t.offset_x + 0.5 * t.scale_x - 0.5) if flip else t.offset_x + 0.5 * t.scale_x - 0.5
    return np.array([[sx, 0.0, ox], [0.0, t.scale_y, t.offset_y + 0.5 * t.scale_y - 0.5]])


def inside(view: View, size: tuple[int, int]) -> bool:
    """Whether the view lies within the frame (a crop, or the whole frame), not an expansion."""
    return view.x0 >= 0 and view.y0 >= 0 and view.x0 + view.width <= size[1] and view.y0 + view.height <= size[0]


def resample_rgb(rgb: np.ndarray, view: View, out_hw: tuple[int, int], flip: bool = False) -> np.ndarray:
    """(K, H, W, 3) uint8 -> (K, oh, ow, 3) uint8 of the view (mirrored when `flip`): one bilinear warp per frame,
    the edge pixels repeated inside the frame, the mean colour past its borders (an expanded view)."""
    size = rgb.shape[1:3]
    matrix = view_matrix(view, out_hw, flip)
    border = cv2.BORDER_REPLICATE if inside(view, size) else cv2.BORDER_CONSTANT
    out = np.empty((rgb.shape[0], *out_hw, 3), np.uint8)
    for k in range(rgb.shape[0]):
        cv2.warpAffine(
            rgb[k], matrix, out_hw[::-1], dst=out[k], flags=cv2.INTER_LINEAR, borderMode=border, borderValue=FILL_RGB
        )
    return out


@njit()
def _spread(n_in: int, start: float, scale: float, n_out: int) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    """Per source pixel i (covering output [(i - start) * scale, (i + 1 - start) * scale)): the output pixels it
    overlaps and the fraction of it in each, (n_in, taps) each (fraction 0 for an unused tap or one outside).
    Compiled: a new view each clip, and numpy's small-array calls cost ~0.1 ms here."""
    taps = math.ceil(scale) + 1
    index = np.empty((n_in, taps), np.int64)
    fraction = np.zeros((n_in, taps), np.float32)
    for i in range(n_in):
        a = (i - start) * scale
        first = math.floor(a)
        for t in range(taps):
            j = first + t
            share = (min(a + scale, j + 1) - max(a, j)) / scale
            if 0 <= j < n_out and share >= 0:
                fraction[i, t] = share
            index[i, t] = min(max(j, 0), n_out - 1)
    return index, fraction


LOW7 = np.uint64(0x7F7F7F7F7F7F7F7F)  # the low 7 bits of each byte of a word
HIGH = np.uint64(0x8080808080808080)  # the high bit of each byte
DE_BRUIJN = 0x03F79D71B4CB0A89  # (lowest set bit * DE_BRUIJN) >> 58 is unique per bit: a table gives its index
LOWEST_BIT = np.zeros(64, np.int64)
LOWEST_BIT[[((1 << i) * DE_BRUIJN % 2**64) >> 58 for i in range(64)]] = np.arange(64)


@njit()
def _accumulate(
    src: np.ndarray,
    words: np.ndarray,
    y_idx: np.ndarray,
    y_frac: np.ndarray,
    x_idx: np.ndarray,
    x_frac: np.ndarray,
    box: np.ndarray,
    acc: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """acc[oy, ox] = sum of src[y, x] * its fractions in (oy, ox) over the rows box[0]:box[1] and words
    box[2]:box[3] of one plane (the view's part). Only non-zero pixels are visited: all-zero words (`words`: the
    plane's rows as uint64) are skipped, and in a word the non-zero bytes are found by bit arithmetic (no branch
    per pixel, which mispredicts), so the cost follows the events, not the frame size. Two taps a pixel (a
    downscale, every view of the standard configs) are unrolled."""
    acc[:] = 0
    two = y_idx.shape[1] == 2 and x_idx.shape[1] == 2
    for y in range(box[0], box[1]):
        r0, r1, fy0, fy1 = acc[y_idx[y, 0]], acc[y_idx[y, -1]], y_frac[y, 0], y_frac[y, -1]
        straddles = fy1 != 0  # the row reaches two output rows (the same answer for the whole row)
        for word in range(box[2], box[3]):
            w = words[y, word]
            if w == 0:  # most words of a sparse window
                continue
            nonzero = (((w & LOW7) + LOW7) | w) & HIGH  # the high bit of each non-zero byte
            while nonzero:
                lowest = nonzero & (~nonzero + np.uint64(1))
                nonzero ^= lowest
                x = 8 * word + (LOWEST_BIT[(lowest * np.uint64(DE_BRUIJN)) >> np.uint64(58)] >> 3)
                v = np.float32(src[y, x])
                if two:
                    a, b, j0, j1 = v * x_frac[x, 0], v * x_frac[x, 1], x_idx[x, 0], x_idx[x, 1]
                    r0[j0] += fy0 * a
                    r0[j1] += fy0 * b
                    if straddles:
                        r1[j0] += fy1 * a
                        r1[j1] += fy1 * b
                    continue
                for ty in range(y_idx.shape[1]):
                    row, fy = acc[y_idx[y, ty]], y_frac[y, ty]
                    for tx in range(x_idx.shape[1]):
                        row[x_idx[x, tx]] += fy * (v * x_frac[x, tx])


@njit()
def _scatter_counts(
    src: np.ndarray,
    words: np.ndarray,
    y_idx: np.ndarray,
    y_frac: np.ndarray,
    x_idx: np.ndarray,
    x_frac: np.ndarray,
    box: np.ndarray,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    for p in range(src.shape[0]):
        _accumulate(src[p], words[p], y_idx, y_frac, x_idx, x_frac, box, out[p])


@njit()
def _scatter_levels(
    src: np.ndarray,
    words: np.ndarray,
    y_idx: np.ndarray,
    y_frac: np.ndarray,
    x_idx: np.ndarray,
    x_frac: np.ndarray,
    box: np.ndarray,
    levels: np.ndarray,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """As _scatter_counts, each plane's counts then turned into event levels by the `levels` table (index =
    floor(count * EVENT_LEVEL_STEPS), clipped), straight into uint8."""
    acc = np.empty((out.shape[1], out.shape[2]), np.float32)
    index = np.empty(out.shape[2], np.int32)
    last = np.int32(levels.shape[0] - 1)
    for p in range(src.shape[0]):
        _accumulate(src[p], words[p], y_idx, y_frac, x_idx, x_frac, box, acc)
        for i in range(acc.shape[0]):
            row, level_row = acc[i], out[p, i]
            for j in range(row.shape[0]):  # the table indices first: this loop vectorises, the lookups cannot
                index[j] = min(np.int32(row[j] * np.float32(EVENT_LEVEL_STEPS)), last)
            for j in range(row.shape[0]):
                level_row[j] = levels[index[j]]


def _planes(counts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., H, W) counts as uint8 planes (P, H, W') and their rows as uint64 words (P, H, W' / 8); W' is W
    padded to a multiple of 8 (zero columns, which no output pixel reads)."""
    if counts.dtype != np.uint8:
        raise TypeError(f"event counts must be uint8 (as converted), not {counts.dtype}")
    h, w = counts.shape[-2:]
    planes = np.ascontiguousarray(counts.reshape(-1, h, w))
    if w % 8:
        planes = np.pad(planes, ((0, 0), (0, 0), (0, 8 - w % 8)))
    return planes, planes.view(np.uint64)


Taps = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # y_idx, y_frac, x_idx, x_frac, box


@lru_cache(maxsize=8)
def _taps(shape: tuple[int, int], view: View, out_hw: tuple[int, int], flip: bool) -> Taps:
    """The per-row and per-column spread tables of the view (x mirrored when `flip`; x padded like _planes) and
    the source box they cover: rows and 8-pixel words (4,) int64. Cached: a clip's windows share them (read-only)."""
    t = view.transform(out_hw)
    y_idx, y_frac = _spread(shape[0], view.y0, t.scale_y, out_hw[0])
    x_idx, x_frac = _spread(shape[1] + (-shape[1]) % 8, view.x0, t.scale_x, out_hw[1])
    x_frac[shape[1] :] = 0
    rows, cols = np.flatnonzero(y_frac.any(axis=1)), np.flatnonzero(x_frac.any(axis=1))
    box = np.array([rows[0], rows[-1] + 1, cols[0] // 8, cols[-1] // 8 + 1] if len(rows) and len(cols) else [0] * 4)
    tables = y_idx, y_frac, (out_hw[1] - 1 - x_idx if flip else x_idx), x_frac, box
    for table in tables:
        table.flags.writeable = False
    return tables


def resample_counts(counts: np.ndarray, view: View, out_hw: tuple[int, int], flip: bool = False) -> np.ndarray:
    """(..., H, W) uint8 event counts -> (..., oh, ow) float32 counts of the view (their sum is the view's),
    mirrored when `flip`; outside the frame is 0."""
    planes, words = _planes(counts)
    out = np.empty((planes.shape[0], *out_hw), np.float32)
    _scatter_counts(planes, words, *_taps(counts.shape[-2:], view, out_hw, flip), out)
    return out.reshape(*counts.shape[:-2], *out_hw)


def resample_events(counts: np.ndarray, view: View, out_hw: tuple[int, int], flip: bool = False) -> np.ndarray:
    """(..., H, W) uint8 event counts -> (..., oh, ow) uint8 event levels of the view: `quantise_events` of
    `resample_counts`, array for array, in one pass without the float32 copy."""
    planes, words = _planes(counts)
    out = np.empty((planes.shape[0], *out_hw), np.uint8)
    _scatter_levels(planes, words, *_taps(counts.shape[-2:], view, out_hw, flip), EVENT_LEVELS, out)
    return out.reshape(*counts.shape[:-2], *out_hw)


def transform_boxes(boxes: np.ndarray, view: View, out_hw: tuple[int, int], flip: bool) -> np.ndarray:
    """(n, K, 4) boxes of the frame -> output pixels (NaN stays NaN), unclipped."""
    out = view.transform(out_hw).to_input(boxes.astype(np.float64))
    if flip:
        out = stack_corners(out_hw[1] - out[..., 2], out[..., 1], out_hw[1] - out[..., 0], out[..., 3])
    return out


def clip_boxes(boxes: np.ndarray, out_hw: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Boxes clipped to the output, and per track whether it stays (in every frame it has a box, at least
    MIN_VISIBLE of its area and a pixel of width and height inside)."""
    h, w = out_hw
    clipped = np.clip(boxes, 0, [w, h, w, h])
    area = (boxes[..., 2] - boxes[..., 0]) * (boxes[..., 3] - boxes[..., 1])
    cw, ch = clipped[..., 2] - clipped[..., 0], clipped[..., 3] - clipped[..., 1]
    visible = (cw >= 1) & (ch >= 1) & (cw * ch >= MIN_VISIBLE * area)
    keep: np.ndarray = np.all(np.where(np.isnan(boxes[..., 0]), True, visible), axis=1)
    return clipped, keep


def geometric(clip: Clip, view: View, out_hw: tuple[int, int], flip: bool = False) -> InputClip:
    """The clip seen through `view` at `out_hw`, mirrored when `flip`, its event counts as uint8 levels; tracks
    leaving the output dropped. The events must be counts (their representation declares `counts`): a resampling
    that keeps their sum is what makes levels of them."""
    representation_class(clip.meta.representation).require_counts("the models' inputs")
    rgb = resample_rgb(clip.rgb, view, out_hw, flip)
    levels = {name: resample_events(e, view, out_hw, flip) for name, e in clip.event_counts.items()}
    boxes, keep = clip_boxes(transform_boxes(clip.boxes, view, out_hw, flip), out_hw)
    return InputClip(
        key=clip.key,
        rgb=rgb,
        boxes=boxes[keep].astype(np.float32),
        classes=tuple(c for c, k in zip(clip.classes, keep) if k),
        track_ids=clip.track_ids[keep],
        moving=clip.moving[keep],
        meta=clip.meta,
        event_levels=levels,
    )


def resize(clip: Clip, out_hw: tuple[int, int]) -> InputClip:
    """The whole frame resized to the model input (evaluation: no augmentation)."""
    return geometric(clip, View.whole(clip.size), out_hw)


def jitter_rgb(rgb: np.ndarray, config: AugmentConfig, rng: np.random.Generator) -> np.ndarray:
    """Brightness, contrast, saturation and hue changes (each with probability `config.jitter`), the same for all
    K frames of (K, h, w, 3) uint8 RGB (done on the K frames as one image: one OpenCV call per change)."""
    draws = rng.random(4) < config.jitter
    alpha = float(rng.uniform(*config.contrast)) if draws[1] else 1.0
    beta = float(rng.uniform(-config.brightness, config.brightness)) if draws[0] else 0.0
    saturation = float(rng.uniform(*config.saturation)) if draws[2] else 1.0
    hue = int(round(rng.uniform(-config.hue, config.hue))) if draws[3] else 0
    k, h, w, _ = rgb.shape
    frames = np.ascontiguousarray(rgb).reshape(k * h, w, 3)
    if alpha != 1.0 or beta != 0.0:
        frames = cv2.LUT(frames, np.clip(alpha * (np.arange(256) - 128.0) + 128.0 + beta, 0, 255).astype(np.uint8))
    if saturation != 1.0:
        grey = cv2.cvtColor(cv2.cvtColor(frames, cv2.COLOR_RGB2GRAY), cv2.COLOR_GRAY2RGB)
        frames = cv2.addWeighted(frames, saturation, grey, 1.0 - saturation, 0.0)
    if hue:
        hsv = cv2.cvtColor(frames, cv2.COLOR_RGB2HSV)
        _shift_hue(hsv.reshape(-1, 3), ((np.arange(256) + hue) % 180).astype(np.uint8))  # 8-bit hue: 0..179
        frames = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    return frames.reshape(k, h, w, 3)


@njit()
def _shift_hue(hsv: np.ndarray, table: np.ndarray) -> None:  # pragma: no cover - compiled
    """hsv[:, 0] = table[hsv[:, 0]] in place: the hue channel only (a 3-channel cv2.LUT costs 3x as much)."""
    for i in range(hsv.shape[0]):
        hsv[i, 0] = table[hsv[i, 0]]


def augment(clip: Clip, out_hw: tuple[int, int], config: AugmentConfig, rng: np.random.Generator) -> InputClip:
    """A random view and flip, resampled to `out_hw`, then RGB jitter: one draw for the whole clip."""
    view = random_view(clip.size, config.zoom, rng)
    flipped = geometric(clip, view, out_hw, flip=bool(rng.random() < config.flip))
    return replace(flipped, rgb=jitter_rgb(flipped.rgb, config, rng))
