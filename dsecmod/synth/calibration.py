"""A plausible DSEC calibration: the same rig (event cam0 / RGB cam1 / RGB cam2 / event cam3, left to right) with
DSEC-like intrinsics, distortion and extrinsics, rectified pairwise with OpenCV as DSEC rectifies its stereo pairs."""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from dsecmod.dsec.calibration import Calibration, calibration_from_dict
from dsecmod.synth.linalg import matmul


def _rotation(rx_deg: float, ry_deg: float, rz_deg: float) -> NDArray[np.float64]:
    return np.asarray(cv2.Rodrigues(np.deg2rad(np.array([rx_deg, ry_deg, rz_deg])))[0], np.float64)


def _transform(rotation: np.ndarray, translation: list[float]) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rotation
    T[:3, 3] = translation
    return T


def _rectify_pair(
    K_a: np.ndarray, D_a: np.ndarray, K_b: np.ndarray, D_b: np.ndarray, size: tuple[int, int], T_ba: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """R_a, R_b, P_a and Q of OpenCV's rectification of the pair (a, b), zero disparity at infinity."""
    R_a, R_b, P_a, P_b, Q, _, _ = cv2.stereoRectify(
        K_a,
        D_a,
        K_b,
        D_b,
        size,
        np.ascontiguousarray(T_ba[:3, :3]),
        T_ba[:3, 3].reshape(3, 1).copy(),
        flags=cv2.CALIB_ZERO_DISPARITY,
        alpha=0,
    )
    return R_a, R_b, P_a, Q


def _matrix(K: np.ndarray) -> list[float]:
    return [float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])]


def synthetic_calibration() -> Calibration:
    """The default calibration of synthetic sequences (values modelled on, not copied from, DSEC's rigs)."""
    event_size, rgb_size = (640, 480), (1440, 1080)
    K0 = np.array([[556.0, 0, 338.0], [0, 556.2, 219.0], [0, 0, 1]])
    D0 = np.array([-0.094, 0.192, -0.0005, 0.0003])
    K1 = np.array([[1262.0, 0, 712.0], [0, 1262.6, 566.0], [0, 0, 1]])
    D1 = np.array([-0.418, 0.183, 0.0006, -0.0008])
    K2 = np.array([[1240.0, 0, 702.0], [0, 1240.4, 552.0], [0, 0, 1]])
    D2 = np.array([-0.421, 0.186, 0.0005, -0.0006])
    K3 = np.array([[554.5, 0, 334.0], [0, 554.4, 224.0], [0, 0, 1]])
    D3 = np.array([-0.095, 0.201, 0.0003, -0.0010])
    T_10 = _transform(_rotation(-0.17, 1.31, -0.56), [-0.0442, 0.0006, -0.0121])
    T_21 = _transform(_rotation(-0.36, -0.02, 0.98), [-0.5095, -0.0021, 0.0052])
    T_32 = _transform(_rotation(0.95, -0.20, 0.20), [-0.0453, -0.0011, 0.0137])
    T_30 = matmul(matmul(T_32, T_21), T_10)
    R0, R3, P0, Q03 = _rectify_pair(K0, D0, K3, D3, event_size, T_30)
    R1, R2, P1, Q12 = _rectify_pair(K1, D1, K2, D2, rgb_size, T_21)

    def raw(
        kind: str, location: str, K: np.ndarray, D: np.ndarray, size: tuple[int, int], T: np.ndarray | None
    ) -> dict[str, Any]:
        d: dict[str, Any] = {"camera_type": kind, "camera_location": location, "is_rectified": False}
        if T is not None:
            d["T_cn_cnm1"] = T.tolist()
        d.update(
            camera_model="pinhole",
            distortion_coeffs=D.tolist(),
            distortion_model="radtan",
            resolution=list(size),
            camera_matrix=_matrix(K),
        )
        return d

    def rect(kind: str, location: str, P: np.ndarray, size: tuple[int, int]) -> dict[str, Any]:
        return {
            "camera_type": kind,
            "camera_location": location,
            "is_rectified": True,
            "camera_model": "pinhole",
            "camera_matrix": _matrix(P),
            "resolution": list(size),
        }

    d = {
        "intrinsics": {
            "cam0": raw("event", "left", K0, D0, event_size, None),
            "camRect0": rect("event", "left", P0, event_size),
            "cam1": raw("frame", "left", K1, D1, rgb_size, T_10),
            "camRect1": rect("frame", "left", P1, rgb_size),
            "cam2": raw("frame", "right", K2, D2, rgb_size, T_21),
            "camRect2": rect("frame", "right", P1, rgb_size),
            "cam3": raw("event", "right", K3, D3, event_size, T_32),
            "camRect3": rect("event", "right", P0, event_size),
        },
        "extrinsics": {
            "T_10": T_10.tolist(),
            "T_21": T_21.tolist(),
            "T_32": T_32.tolist(),
            "R_rect0": R0.tolist(),
            "R_rect1": R1.tolist(),
            "R_rect2": R2.tolist(),
            "R_rect3": R3.tolist(),
        },
        "disparity_to_depth": {"cams_03": Q03.tolist(), "cams_12": Q12.tolist()},
    }
    return calibration_from_dict(d)
