"""The camera's rotation from the flows of background cells, and the per-frame ego-motion record.

A static point's image flow under camera motion (rotation w, translation T) is `u = B(p) w + (T_z / Z)(p - e)`:
a rotational part that needs no depth (`rotational_basis`) and a translational part that points away from the
focus of expansion e and scales with inverse depth. `fit_ego_motion` explains many cells' flows as one such
motion, with one inverse depth per cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

TILT_PRIOR_CELLS = 10.0  # the pitch and roll rates are held near zero with this many cells' weight
YAW_PRIOR_CELLS = 1e-4  # the yaw rate with next to none (a car yaws freely)
EGO_FIT_ITERATIONS = 30  # rounds of alternating least squares
MAD_TO_SIGMA = 1.4826  # a normal distribution's sigma per median absolute deviation
HUBER_K = 1.5  # Huber weights: residuals beyond this many robust sigmas are down-weighted ...
HUBER_SCALE_FLOOR_PX_S = 5.0  # ... with that sigma at least this (flow of pixel-rounded events is not sharper)
MIN_REACH_PX2 = 1.0  # a cell's squared distance from the foe is at least this (a cell at the foe says no depth)
RESIDUAL_EPSILON_PX_S = 1e-9
ROTATION_SMOOTHING_FRAMES = 1  # a frame's rotation is the median over this many frames on either side


@dataclass(frozen=True)
class EgoMotion:
    """One frame's camera motion: rotation (rad/s, the camera's axes, its pitch rate corrected by the road; the
    focus of expansion is the principal point), the background cells' centres and inverse times to contact, and
    the road's speed-to-height ratio k with its contrast gain (NaN where too few road events)."""

    omega: NDArray[np.float64]
    cell_xy: NDArray[np.float64]
    cell_rho: NDArray[np.float64]
    ground_k: float
    ground_gain: float


def rotational_basis(px: np.ndarray, py: np.ndarray, focal: float, cx: float, cy: float) -> np.ndarray:
    """(N, 2, 3): the image flow (px/s) at pixels (px, py) per unit rotation rate about the camera's axes."""
    xn, yn = (px - cx) / focal, (py - cy) / focal
    basis = np.empty((len(px), 2, 3))
    basis[:, 0] = np.stack([xn * yn, -(1 + xn**2), yn], axis=1)
    basis[:, 1] = np.stack([1 + yn**2, -xn * yn, -xn], axis=1)
    return basis * focal


def fit_ego_motion(
    cell_xy: np.ndarray,
    flow: np.ndarray,
    weight: np.ndarray,
    focal: float,
    cx: float,
    cy: float,
    foe: np.ndarray,
    tilt_prior_cells: float = TILT_PRIOR_CELLS,
    iterations: int = EGO_FIT_ITERATIONS,
) -> tuple[np.ndarray, np.ndarray]:
    """(omega, rho per cell) explaining the cells' flows as one rigid motion of a static world with its focus of
    expansion at `foe`, by alternating least squares with Huber weights; pitch and roll rates are held near zero
    with the weight of `tilt_prior_cells` cells (a car yaws; it pitches and rolls only on its springs)."""
    basis = rotational_basis(cell_xy[:, 0], cell_xy[:, 1], focal, cx, cy)
    away = cell_xy - foe
    reach = np.maximum(np.sum(away**2, axis=1), MIN_REACH_PX2)
    ridge = np.diag(np.array([tilt_prior_cells, YAW_PRIOR_CELLS, tilt_prior_cells]) * focal**2)
    omega, robust, rho = np.zeros(3), np.ones(len(flow)), np.zeros(len(flow))
    design = basis.reshape(-1, 3)
    for _ in range(iterations):
        rho = np.clip(np.sum((flow - basis @ omega) * away, axis=1) / reach, 0.0, None)
        w = np.repeat(weight * robust, 2)
        target = (flow - rho[:, None] * away).reshape(-1)
        omega = np.linalg.solve(design.T @ (design * w[:, None]) + ridge, design.T @ (target * w))
        residual = np.linalg.norm(flow - basis @ omega - rho[:, None] * away, axis=1)
        scale = max(MAD_TO_SIGMA * float(np.median(residual)), HUBER_SCALE_FLOOR_PX_S)
        robust = np.minimum(1.0, HUBER_K * scale / np.maximum(residual, RESIDUAL_EPSILON_PX_S))
    return omega, rho


def smoothed_rotation(ego: list[EgoMotion | None], frames: int = ROTATION_SMOOTHING_FRAMES) -> np.ndarray:
    """(n_frames, 3): each frame's rotation, median over `frames` on either side (0 where the world is still): a
    car's rotation changes slowly, one frame's fit can be off."""
    omega = np.array([e.omega if e is not None else (np.nan,) * 3 for e in ego]).reshape(-1, 3)
    out = np.zeros_like(omega)
    for f in range(len(ego)):
        near = omega[max(f - frames, 0) : f + frames + 1]
        if ego[f] is not None:
            out[f] = np.nanmedian(near, axis=0)
    return out
