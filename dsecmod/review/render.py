"""Pictures for people: event-window tensors as colour images, and boxes drawn onto images (preview, docs).

Event colours follow the usual convention: ON events red, OFF events blue, on black; both at a pixel give magenta.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import cast

import cv2
import numpy as np

from dsecmod.events.representations import Drawing
from dsecmod.jit import njit

ON_RGB = np.array([255, 64, 32], np.float32)
OFF_RGB = np.array([32, 128, 255], np.float32)
COUNT_FULL_SCALE = 4  # events at a pixel shown at full colour (histograms); fewer fade towards black


def _ramp(value: np.ndarray) -> np.ndarray:
    """Display weight in [0, 1]: a square-root ramp to COUNT_FULL_SCALE, so single events stay visible."""
    return np.minimum(1.0, np.sqrt(np.asarray(value, np.float32) / COUNT_FULL_SCALE))


def _colour(on: np.ndarray, off: np.ndarray) -> np.ndarray:
    return cast(np.ndarray, np.minimum(on[..., None] * ON_RGB + off[..., None] * OFF_RGB, 255).astype(np.uint8))


# a polarity histogram's pixel, its OFF and ON counts clipped at COUNT_FULL_SCALE, is one of LEVELS^2 levels
# (ON * LEVELS + OFF); LEVEL_RGB holds each level's colour
LEVELS = COUNT_FULL_SCALE + 1
LEVEL_RGB = _colour(*np.meshgrid(_ramp(np.arange(LEVELS)), _ramp(np.arange(LEVELS)), indexing="ij")).reshape(
    LEVELS * LEVELS, 3
)


def level_name(level: int) -> str:
    """What a level means, e.g. 'ON 2, OFF 4+' (shown when hovering a pixel in rerun)."""
    on, off = divmod(level, LEVELS)
    return ", ".join(f"{name} {n}{'+' if n == COUNT_FULL_SCALE else ''}" for name, n in (("ON", on), ("OFF", off)))


@njit()
def _levels_kernel(tensor: np.ndarray, full: int) -> np.ndarray:
    h, w = tensor.shape[1], tensor.shape[2]
    out = np.empty((h, w), np.uint8)
    for y in range(h):
        for x in range(w):
            out[y, x] = min(tensor[1, y, x], full) * (full + 1) + min(tensor[0, y, x], full)
    return out


def histogram_levels(tensor: np.ndarray) -> np.ndarray:
    """A uint8 (2, H, W) polarity histogram as (H, W) uint8 levels: one byte a pixel, coloured by LEVEL_RGB."""
    return _levels_kernel(tensor, COUNT_FULL_SCALE)


def window_image(tensor: np.ndarray, drawing: Drawing) -> np.ndarray:
    """One event-window tensor (C, H, W) as an (H, W, 3) uint8 RGB image, drawn as its representation declares
    (`Representation.drawing`): `levels` through LEVEL_RGB, `image` as it is, `polarity` (OFF/ON channels) and
    `signed` (the sum over channels, positive as ON) as ON/OFF colours: as they are where they lie in [0, 1] (time
    surfaces), else through the count ramp."""
    if drawing == "image":
        return np.ascontiguousarray(tensor.transpose(1, 2, 0))
    if drawing == "levels":
        return np.take(LEVEL_RGB, histogram_levels(tensor), axis=0)
    if drawing == "polarity":
        off, on = tensor[0].astype(np.float32), tensor[1].astype(np.float32)
    else:
        signed = tensor.astype(np.float32).sum(axis=0)
        on, off = np.maximum(signed, 0), np.maximum(-signed, 0)
    if max(on.max(initial=0), off.max(initial=0)) <= 1.0:
        return _colour(on, off)
    return _colour(_ramp(on), _ramp(off))


@dataclass(frozen=True)
class DrawnBox:
    """A box to draw: pixel corners, an RGB colour, a short label drawn on the image (may be empty), the full text
    for rerun's selection panel, and whether it is drawn solid or dashed."""

    x1: float
    y1: float
    x2: float
    y2: float
    color: tuple[int, int, int]
    label: str = ""
    dashed: bool = False
    thickness: int = 1
    info: str = ""


def draw_boxes(image: np.ndarray, boxes: Iterable[DrawnBox], scale: float = 1.0) -> np.ndarray:
    """`image` (H, W, 3 RGB) with the boxes drawn on a copy; `scale` maps box pixels to image pixels."""
    out = image.copy()
    for b in boxes:
        p1 = (int(round(b.x1 * scale)), int(round(b.y1 * scale)))
        p2 = (int(round(b.x2 * scale)), int(round(b.y2 * scale)))
        if b.dashed:
            _dashed_rectangle(out, p1, p2, b.color, b.thickness)
        else:
            cv2.rectangle(out, p1, p2, b.color, b.thickness, cv2.LINE_AA)
        if b.label:
            cv2.putText(
                out, b.label, (p1[0], max(9, p1[1] - 3)), cv2.FONT_HERSHEY_SIMPLEX, 0.35, b.color, 1, cv2.LINE_AA
            )
    return out


def _dashed_rectangle(
    image: np.ndarray,
    p1: tuple[int, int],
    p2: tuple[int, int],
    color: tuple[int, int, int],
    thickness: int,
    dash: int = 4,
) -> None:
    (x1, y1), (x2, y2) = p1, p2
    for a, b in (((x1, y1), (x2, y1)), ((x2, y1), (x2, y2)), ((x2, y2), (x1, y2)), ((x1, y2), (x1, y1))):
        length = max(abs(b[0] - a[0]), abs(b[1] - a[1]))
        for s in range(0, length, 2 * dash):
            e = min(s + dash, length)
            start = (a[0] + (b[0] - a[0]) * s // max(length, 1), a[1] + (b[1] - a[1]) * s // max(length, 1))
            end = (a[0] + (b[0] - a[0]) * e // max(length, 1), a[1] + (b[1] - a[1]) * e // max(length, 1))
            cv2.line(image, start, end, color, thickness, cv2.LINE_AA)


def caption(image: np.ndarray, text: str) -> np.ndarray:
    """`image` with `text` in its top-left corner on a dark band (in place, returned)."""
    cv2.rectangle(image, (0, 0), (min(image.shape[1], 8 + 7 * len(text)), 16), (0, 0, 0), -1)
    cv2.putText(image, text, (4, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return image
