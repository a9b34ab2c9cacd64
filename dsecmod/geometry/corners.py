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
