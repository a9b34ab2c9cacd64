"""The infinite-depth homography from the rectified left RGB camera (camRect1) to the rectified left event camera
(camRect0).

It ignores the 4.4 cm translation between cam0 and cam1, so it is exact only for points far away; close objects show
parallax. An exact alignment needs depth (disparity).
"""

from __future__ import annotations

import numpy as np

from dsecmod.dsec.calibration import Calibration


def rgb_to_event_homography(calib: Calibration) -> np.ndarray:
    """H (3x3): rectified-RGB pixel -> rectified-event pixel, `K_rect0 R_rect0 R_10ᵀ R_rect1ᵀ K_rect1⁻¹`.

    Read right to left: camRect1 pixel -> camRect1 ray -> cam1 -> cam0 -> camRect0 -> camRect0 pixel. T_10 maps a
    point from cam0 into cam1, so going from cam1 into cam0 takes R_10ᵀ (DSEC-Detection's `compute_remapping`).
    """
    K_rect0 = calib.cameras["camRect0"].K
    K_rect1 = calib.cameras["camRect1"].K
    return K_rect0 @ calib.R_rect0 @ calib.R_10.T @ calib.R_rect1.T @ np.linalg.inv(K_rect1)


def apply_homography(H: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Map pixel coordinates (any equal shapes, float64 results) through the homography H."""
    u = H[0, 0] * x + H[0, 1] * y + H[0, 2]
    v = H[1, 0] * x + H[1, 1] * y + H[1, 2]
    w = H[2, 0] * x + H[2, 1] * y + H[2, 2]
    return u / w, v / w


def homography_summary(H: np.ndarray, rgb_size: tuple[int, int]) -> str:
    """One phrase: the scale from RGB to event pixels and where the RGB image centre lands."""
    w, h = rgb_size
    cx, cy = (w - 1) / 2, (h - 1) / 2
    (u0, u1), (v0, v1) = apply_homography(H, np.array([cx, cx + 1.0]), np.array([cy, cy]))
    scale = float(np.hypot(u1 - u0, v1 - v0))
    return (
        f"H camRect1->camRect0 {scale:.4f} event px per RGB px, RGB centre ({cx:.1f}, {cy:.1f}) -> ({u0:.1f}, {v0:.1f})"
    )
