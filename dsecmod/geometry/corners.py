"""Box corners, the one way boxes are built: a box is x1, y1, x2, y2 along the last axis of an array, and a table
(labels, detections) names them by the columns `CORNERS`. numpy only, so the evaluation and the datasets use it
without the calibration and OpenCV imports of `geometry.boxes`."""

from __future__ import annotations

import numpy as np

CORNERS = ("x1", "y1", "x2", "y2")


def stack_corners(x1: np.ndarray, y1: np.ndarray, x2: np.ndarray, y2: np.ndarray) -> np.ndarray:
    """(..., 4) boxes from four corner arrays of one shape."""
    return np.stack([x1, y1, x2, y2], axis=-1)


def table_corners(table: np.ndarray) -> np.ndarray:
    """(n, 4) float64 boxes of a structured table with the `CORNERS` columns."""
    return stack_corners(*(table[c].astype(np.float64) for c in CORNERS))


def box_area(boxes: np.ndarray) -> np.ndarray:
    """Area of each (n, 4) box."""
    area: np.ndarray = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    return area


def paired_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise IoU of two (n, 4) corner arrays (box i of `a` with box i of `b`); 0 where the union is empty."""
    iw = np.clip(np.minimum(a[:, 2], b[:, 2]) - np.maximum(a[:, 0], b[:, 0]), 0, None)
    ih = np.clip(np.minimum(a[:, 3], b[:, 3]) - np.maximum(a[:, 1], b[:, 1]), 0, None)
    inter = iw * ih
    union = box_area(a) + box_area(b) - inter
    ratio: np.ndarray = np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)
    return ratio
