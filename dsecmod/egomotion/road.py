"""The camera's speed over its height, and its pitch rate, from the road's events.

The road is a plane below a level camera: a point of it at row y has inverse time to contact
`rho = k (y - y_horizon) / f` with k = T_z / camera height, so its flow is `u = B(p) w + rho (p - e)`. The road's
events warped by that flow are sharpest at the true k and pitch rate (contrast maximisation with a parametric flow
field); the road's known depth pins down the pitch rate better than the background cells do.
"""

from __future__ import annotations

import numpy as np

from dsecmod.dsec.sequence import EVENT_HEIGHT, EVENT_WIDTH
from dsecmod.egomotion.contrast import sum_of_squares, vote
from dsecmod.egomotion.ego import EgoMotion, rotational_basis
from dsecmod.jit import njit

SPEED_PER_HEIGHT_MAX_PER_S = 20.0  # k = T_z / camera height is searched from 0 to this (1/s)
PITCH_CORRECTION_MAX_RAD_S = 0.1  # the road corrects the pitch rate by at most this
SPEED_GRID_STEPS = 20  # k is first tried on this many steps from 0 to its maximum (21 values) ...
PATTERN_ROUNDS = 4  # ... then k and pitch by a pattern search: this many rounds, each halving the steps ...
PATTERN_MOVES = 8  # ... of at most this many moves to the best of the eight neighbours
PITCH_FIRST_STEPS = 4  # the pattern search's first pitch step is the maximum correction over this
GROUND_ROWS_ABOVE_HORIZON_PX = 10.0  # the road's vote image starts this far above the horizon ...
GROUND_PAD_ROWS = 20  # ... and reaches this many rows below the image ...
GROUND_PAD_COLUMNS = 2  # ... and this many columns beside it
SHARPNESS_FLOOR = 1e-9  # the gain's denominator is at least this (a road without events)
GROUND_MIN_GAIN = 1.2  # a frame's k counts when it sharpens the road this much over no motion ...
SPEED_SMOOTHING_FRAMES = 5  # ... and k is the median of the frames that count within this many on either side


@njit(fastmath=True)
def ground_sharpness(
    x: np.ndarray,
    y: np.ndarray,
    t: np.ndarray,
    rot_x: np.ndarray,
    rot_y: np.ndarray,
    pitch_x: np.ndarray,
    pitch_y: np.ndarray,
    pitch: float,
    k: float,
    horizon: float,
    focal: float,
    cx: float,
    cy: float,
    image: np.ndarray,
    y0: float,
) -> float:  # pragma: no cover - compiled
    """Sum of squares of the bilinear vote of events warped to t = 0 by the ground plane's flow: their rotational
    flow (rot_x, rot_y) with `pitch` times the flow of a unit pitch rate (pitch_x, pitch_y) added, plus the
    translation `k (y - horizon) / f (p - e)` with e at (cx, cy); rows from y0."""
    image[:] = 0.0
    for i in range(x.shape[0]):
        rho = k * (y[i] - horizon) / focal
        gx = x[i] - (rot_x[i] + pitch * pitch_x[i] + rho * (x[i] - cx)) * t[i]
        gy = y[i] - (rot_y[i] + pitch * pitch_y[i] + rho * (y[i] - cy)) * t[i] - y0
        vote(image, gx, gy)
    return sum_of_squares(image)


@njit(fastmath=True)
def best_ground_motion(
    x: np.ndarray,
    y: np.ndarray,
    t: np.ndarray,
    rot_x: np.ndarray,
    rot_y: np.ndarray,
    pitch_x: np.ndarray,
    pitch_y: np.ndarray,
    horizon: float,
    focal: float,
    cx: float,
    cy: float,
    k_max: float,
    pitch_max: float,
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """(k, pitch, gain): the speed-to-height ratio and the correction of the pitch rate (flow per unit pitch rate:
    pitch_x, pitch_y) whose ground-plane flow makes the road's events sharpest, and the sharpness there over that
    with no translation. k on 21 values from 0 to k_max, then both by a pattern search (the best of the eight
    neighbours until none is better, then half the steps, four times)."""
    y0 = horizon - GROUND_ROWS_ABOVE_HORIZON_PX
    image = np.zeros((int(EVENT_HEIGHT - y0) + GROUND_PAD_ROWS, EVENT_WIDTH + GROUND_PAD_COLUMNS))

    def sharpness(k: float, pitch: float) -> float:
        return ground_sharpness(x, y, t, rot_x, rot_y, pitch_x, pitch_y, pitch, k, horizon, focal, cx, cy, image, y0)

    k, pitch, top = 0.0, 0.0, -1.0
    for j in range(SPEED_GRID_STEPS + 1):
        value = sharpness(j * k_max / SPEED_GRID_STEPS, 0.0)
        if value > top:
            top, k = value, j * k_max / SPEED_GRID_STEPS
    step_k, step_pitch = k_max / (2 * SPEED_GRID_STEPS), pitch_max / PITCH_FIRST_STEPS
    for _ in range(PATTERN_ROUNDS):  # the two trade along a diagonal (both steepen the road's flow downwards)
        for _ in range(PATTERN_MOVES):
            best_k, best_pitch = k, pitch
            for a in range(-1, 2):
                for b in range(-1, 2):
                    trial_k, trial_pitch = k + a * step_k, pitch + b * step_pitch
                    if (a == 0 and b == 0) or trial_k < 0 or abs(trial_pitch) > pitch_max:
                        continue
                    value = sharpness(trial_k, trial_pitch)
                    if value > top:
                        top, best_k, best_pitch = value, trial_k, trial_pitch
            if best_k == k and best_pitch == pitch:
                break
            k, pitch = best_k, best_pitch
        step_k /= 2
        step_pitch /= 2
    return k, pitch, top / max(sharpness(0.0, pitch), SHARPNESS_FLOOR)


def ground_motion(
    x: np.ndarray,
    y: np.ndarray,
    t: np.ndarray,
    omega: np.ndarray,
    intrinsics: tuple[float, float, float],
    k_max: float = SPEED_PER_HEIGHT_MAX_PER_S,
    pitch_max: float = PITCH_CORRECTION_MAX_RAD_S,
) -> tuple[float, float, float]:
    """(k, pitch correction, gain) of the road's events (x, y: rectified px, t: s from the window's centre) under
    the camera's rotation `omega` (rad/s), for a level camera whose horizon and focus of expansion are the
    principal point of `intrinsics` (focal, cx, cy). A car pitches on its springs at 1-3 Hz: the cells' fit holds
    the pitch rate near zero, the road corrects it by at most `pitch_max`."""
    focal, cx, cy = intrinsics
    basis = rotational_basis(x, y, focal, cx, cy)
    rotation = basis @ omega
    k, pitch, gain = best_ground_motion(
        x,
        y,
        t,
        np.ascontiguousarray(rotation[:, 0]),
        np.ascontiguousarray(rotation[:, 1]),
        np.ascontiguousarray(basis[:, 0, 0]),
        np.ascontiguousarray(basis[:, 1, 0]),
        cy,
        focal,
        cx,
        cy,
        k_max,
        pitch_max,
    )
    return float(k), float(pitch), float(gain)


def speed_per_height(
    ego: list[EgoMotion | None], min_gain: float = GROUND_MIN_GAIN, frames: int = SPEED_SMOOTHING_FRAMES
) -> np.ndarray:
    """k = T_z / camera height per frame: the median of the road's k over the frames within `frames` whose road
    it sharpened by `min_gain` (speed changes slowly; a frame whose road is textureless or hidden does not count);
    0 where the world is still; interpolated between known frames."""
    measured = np.array([e.ground_k if e is not None else np.nan for e in ego])
    gain = np.array([e.ground_gain if e is not None else np.nan for e in ego])
    good = np.flatnonzero(np.isfinite(measured) & (gain >= min_gain))
    k = np.full(len(ego), np.nan)
    for f, e in enumerate(ego):
        if e is None:
            k[f] = 0.0
            continue
        near = good[np.abs(good - f) <= frames]
        if len(near):
            k[f] = float(np.median(measured[near]))
    known = np.flatnonzero(np.isfinite(k))
    return np.interp(np.arange(len(ego)), known, k[known]) if len(known) else k
