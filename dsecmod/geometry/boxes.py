"""Bounding boxes between the distorted event frame (cam0, DSEC-Detection's labels) and the rectified one (camRect0).

Distortion bends straight box edges, so a box's corners are not enough: each side is sampled, the points are mapped,
and the result is the bounding box of the mapped outline, clipped to the image. Boxes are [x1, y1, x2, y2] in
pixels with OpenCV's convention (integer coordinates are pixel centres); clipping is to [0, W] x [0, H].
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from dsecmod.dsec.calibration import Calibration
from dsecmod.geometry.corners import stack_corners
from dsecmod.geometry.radtan import project_rectified_to_raw

PointMap = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]

SAMPLES_PER_SIDE = 16
# the default 5 iterations of cv2.undistortPoints leave ~0.01 px; as in dsecmod.dsec.rectify
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)


def distorted_to_rectified_boxes(
    boxes: np.ndarray, calib: Calibration, samples_per_side: int = SAMPLES_PER_SIDE
) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) float64 rectified boxes and an (N,) bool `valid` (non-empty after clipping) from distorted boxes."""
    raw, rect = calib.cameras["cam0"], calib.cameras["camRect0"]

    def undistort(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        points = np.stack([x.ravel(), y.ravel()], axis=1).reshape(-1, 1, 2)
        out = cv2.undistortPoints(
            points, raw.K, raw.distortion, R=calib.R_rect0, P=rect.K, criteria=UNDISTORT_CRITERIA
        ).reshape(-1, 2)
        return out[:, 0].reshape(x.shape), out[:, 1].reshape(y.shape)

    return _map_boxes(boxes, undistort, rect.resolution, samples_per_side)


def rectified_to_distorted_boxes(
    boxes: np.ndarray, calib: Calibration, samples_per_side: int = SAMPLES_PER_SIDE
) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4) float64 distorted boxes and an (N,) bool `valid` (non-empty after clipping) from rectified boxes."""
    raw, rect = calib.cameras["cam0"], calib.cameras["camRect0"]

    def distort(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        assert raw.distortion is not None  # a raw Camera always has it
        return project_rectified_to_raw(x, y, rect.K, calib.R_rect0, raw.K, raw.distortion)

    return _map_boxes(boxes, distort, raw.resolution, samples_per_side)


def box_outline(boxes: np.ndarray, samples_per_side: int) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4 * samples_per_side) x and y of points along each box's four sides, corners included."""
    x1, y1, x2, y2 = (boxes[:, i : i + 1] for i in range(4))
    s = np.linspace(0.0, 1.0, samples_per_side)[None, :]
    along_x = x1 + s * (x2 - x1)
    along_y = y1 + s * (y2 - y1)
    ones = np.ones_like(s)
    x = np.concatenate([along_x, along_x, x1 * ones, x2 * ones], axis=1)
    y = np.concatenate([y1 * ones, y2 * ones, along_y, along_y], axis=1)
    return x, y


def _map_boxes(
    boxes: np.ndarray, point_map: PointMap, resolution: tuple[int, int], samples_per_side: int
) -> tuple[np.ndarray, np.ndarray]:
    boxes = np.asarray(boxes, dtype=np.float64)
    if boxes.ndim != 2 or boxes.shape[1] != 4:
        raise ValueError(f"boxes must have shape (N, 4) [x1, y1, x2, y2], got {boxes.shape}")
    if samples_per_side < 2:
        raise ValueError(f"samples_per_side is {samples_per_side}, need at least the two corners")
    if len(boxes) == 0:
        return np.empty((0, 4)), np.empty(0, dtype=bool)
    x, y = point_map(*box_outline(boxes, samples_per_side))
    w, h = resolution
    with np.errstate(invalid="ignore"):  # NaN boxes stay NaN and are flagged below
        out = stack_corners(x.min(axis=1), y.min(axis=1), x.max(axis=1), y.max(axis=1))
        out = np.clip(out, 0.0, [w, h, w, h])
        valid = np.isfinite(out).all(axis=1) & (out[:, 2] > out[:, 0]) & (out[:, 3] > out[:, 1])
    return out, valid
