"""DSEC's `rectify_map.h5`: the forward map from distorted sensor pixels to the rectified event camera.

`rectify_map[y, x] = (x_rect, y_rect)`, float32, shape (480, 640, 2): where the raw pixel (x, y) of cam0 lands in
camRect0. It is a forward map, not a `cv2.remap` map; values may fall outside the image.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import h5py
import numpy as np

from dsecmod.dsec.calibration import Calibration, Camera
from dsecmod.dsec.h5 import open_h5, reading
from dsecmod.errors import DsecmodError
from dsecmod.files import atomic_path

DATASET = "rectify_map"


@dataclass(frozen=True)
class RectifyMap:
    """A forward rectification map for one event camera: `xy[y, x] = (x_rect, y_rect)`."""

    xy: np.ndarray

    def __post_init__(self) -> None:
        if self.xy.ndim != 3 or self.xy.shape[2] != 2:
            raise ValueError(f"rectify map must have shape (H, W, 2), got {self.xy.shape}")

    @property
    def width(self) -> int:
        return int(self.xy.shape[1])

    @property
    def height(self) -> int:
        return int(self.xy.shape[0])

    @classmethod
    def from_h5(cls, path: str | Path) -> RectifyMap:
        with open_h5(path, "rectify map") as f, reading(path, "rectify map"):
            if DATASET not in f:
                raise DsecmodError(
                    f"rectify map file has no dataset '{DATASET}'", path, "download rectify_map.h5 again"
                )
            xy = f[DATASET][()]
        if xy.ndim != 3 or xy.shape[2] != 2:
            raise DsecmodError(f"rectify_map has shape {xy.shape}, expected (480, 640, 2)", path, "download it again")
        return cls(np.ascontiguousarray(xy, dtype=np.float32))

    @classmethod
    def from_calibration(cls, calib: Calibration, side: str = "left") -> RectifyMap:
        """Rebuild the map from cam_to_cam.yaml: undo radtan distortion of cam0 (cam3 for the right), rotate by
        R_rect, project with camRect's K -- what `cv2.undistortPoints(pts, K, D, R=R_rect, P=K_rect)` does."""
        raw, rect, rotation = (
            (calib.cameras["cam0"], calib.cameras["camRect0"], calib.R_rect["R_rect0"])
            if side == "left"
            else (calib.cameras["cam3"], calib.cameras["camRect3"], calib.R_rect["R_rect3"])
        )
        return cls(forward_rectify_map(raw, rect, rotation))

    def apply(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rectified float coordinates of integer sensor pixels (x, y); a flat `np.take`, the fastest lookup."""
        flat = y.astype(np.int64) * self.width + x.astype(np.int64)
        table = self.xy.reshape(-1, 2)
        return np.take(table[:, 0], flat), np.take(table[:, 1], flat)

    def write(self, path: str | Path) -> None:
        """Write as DSEC does: one float32 dataset `rectify_map` of shape (H, W, 2), atomically."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
            f.create_dataset(DATASET, data=self.xy.astype(np.float32))


def forward_rectify_map(raw: Camera, rect: Camera, rotation: np.ndarray) -> np.ndarray:
    """(H, W, 2) float32: each raw pixel of `raw` undistorted, rotated into `rect` and projected with its K."""
    if raw.distortion is None:
        raise ValueError(f"{raw.name} has no distortion coefficients")
    w, h = raw.resolution
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    points = np.stack([xs.ravel(), ys.ravel()], axis=1).reshape(-1, 1, 2)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)  # the default 5 iterations leave ~0.01 px
    undistorted = cv2.undistortPoints(points, raw.K, raw.distortion, R=rotation, P=rect.K, criteria=criteria)
    return undistorted.reshape(h, w, 2).astype(np.float32)
