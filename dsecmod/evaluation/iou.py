"""Box and tube overlap as ACT computes it: boxes are inclusive pixel ranges, so a box's area is
(x2 - x1 + 1) * (y2 - y1 + 1) and two boxes sharing one pixel column overlap by one.

The names say the convention (`_inclusive`): continuous boxes, area (x2 - x1) * (y2 - y1), are a different IoU.
`box_iou_inclusive` is the vectorised numpy form for whole sets; `box_iou_inclusive_one` and `tube_iou` (which
averages it over frames) are the numba forms the matching and NMS kernels call. Tubes are ragged: tube i covers frames start[i] .. start[i] + length[i] - 1, its
boxes are rows offset[i] .. offset[i] + length[i] - 1 of one (n, 4) array.
"""

from __future__ import annotations

import numpy as np

from dsecmod.jit import njit


def box_area_inclusive(boxes: np.ndarray) -> np.ndarray:
    """Inclusive-pixel areas of (..., 4) boxes x1, y1, x2, y2."""
    area: np.ndarray = (boxes[..., 2] - boxes[..., 0] + 1) * (boxes[..., 3] - boxes[..., 1] + 1)
    return area


def box_iou_inclusive(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n, m) IoU of every box of `a` (n, 4) with every box of `b` (m, 4)."""
    a = np.asarray(a, np.float64)[:, None, :]
    b = np.asarray(b, np.float64)[None, :, :]
    w = np.maximum(0.0, np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]) + 1)
    h = np.maximum(0.0, np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]) + 1)
    inter = w * h
    iou: np.ndarray = inter / (box_area_inclusive(a) + box_area_inclusive(b) - inter)
    return iou


@njit()
def box_iou_inclusive_one(a: np.ndarray, b: np.ndarray) -> float:
    """IoU of two (4,) boxes, inclusive pixels."""
    w = min(a[2], b[2]) - max(a[0], b[0]) + 1.0
    h = min(a[3], b[3]) - max(a[1], b[1]) + 1.0
    if w <= 0.0 or h <= 0.0:
        return 0.0
    inter = w * h
    iou: float = inter / ((a[2] - a[0] + 1.0) * (a[3] - a[1] + 1.0) + (b[2] - b[0] + 1.0) * (b[3] - b[1] + 1.0) - inter)
    return iou


@njit()
def tube_iou(
    start_a: int, length_a: int, boxes_a: np.ndarray, start_b: int, length_b: int, boxes_b: np.ndarray
) -> float:
    """Spatio-temporal IoU (ACT's iou3dt): temporal IoU x mean box IoU over the frames both tubes cover.
    `boxes_a` / `boxes_b` are the tubes' own (length, 4) rows."""
    first = max(start_a, start_b)
    last = min(start_a + length_a, start_b + length_b) - 1
    if last < first:
        return 0.0
    total = 0.0
    for f in range(first, last + 1):
        total += box_iou_inclusive_one(boxes_a[f - start_a], boxes_b[f - start_b])
    overlap = last - first + 1
    union = max(start_a + length_a, start_b + length_b) - min(start_a, start_b)
    return (total / overlap) * (overlap / union)


@njit()
def tube_iou_matrix(
    start_a: np.ndarray,
    length_a: np.ndarray,
    offset_a: np.ndarray,
    boxes_a: np.ndarray,
    start_b: np.ndarray,
    length_b: np.ndarray,
    offset_b: np.ndarray,
    boxes_b: np.ndarray,
) -> np.ndarray:
    """(n, m) spatio-temporal IoU of every ragged tube of set a with every one of set b."""
    out = np.zeros((start_a.shape[0], start_b.shape[0]))
    for i in range(start_a.shape[0]):
        rows_a = boxes_a[offset_a[i] : offset_a[i] + length_a[i]]
        for j in range(start_b.shape[0]):
            rows_b = boxes_b[offset_b[j] : offset_b[j] + length_b[j]]
            out[i, j] = tube_iou(start_a[i], length_a[i], rows_a, start_b[j], length_b[j], rows_b)
    return out
