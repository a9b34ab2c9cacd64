"""The radial-tangential (radtan, OpenCV `k1 k2 p1 p2`) distortion model that DSEC calibrates its cameras with."""

from __future__ import annotations

import numpy as np


def distort_normalized(xn: np.ndarray, yn: np.ndarray, coeffs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Apply radtan distortion to normalised image coordinates (x/z, y/z)."""
    k1, k2, p1, p2 = (float(c) for c in coeffs[:4])
    r2 = xn * xn + yn * yn
    radial = 1.0 + k1 * r2 + k2 * r2 * r2
    xd = xn * radial + 2.0 * p1 * xn * yn + p2 * (r2 + 2.0 * xn * xn)
    yd = yn * radial + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xn * yn
    return xd, yd


def project_rectified_to_raw(
    x_rect: np.ndarray,
    y_rect: np.ndarray,
    K_rect: np.ndarray,
    R_rect: np.ndarray,
    K_raw: np.ndarray,
    coeffs: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Map rectified pixels back to raw (distorted) pixels: K_rect^-1, rotate by R_rect^T, distort, K_raw."""
    rays = np.linalg.inv(K_rect) @ np.stack([x_rect.ravel(), y_rect.ravel(), np.ones(x_rect.size)])
    rays = R_rect.T @ rays
    xd, yd = distort_normalized(rays[0] / rays[2], rays[1] / rays[2], coeffs)
    u = K_raw[0, 0] * xd + K_raw[0, 1] * yd + K_raw[0, 2]
    v = K_raw[1, 1] * yd + K_raw[1, 2]
    return u.reshape(x_rect.shape), v.reshape(y_rect.shape)
