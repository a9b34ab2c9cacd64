"""Moving or static, decided from the events: ego-motion from the background, then a test per track.

A static point's image flow under camera motion (rotation w, translation T) is `u = B(p) w + (T_z / Z)(p - e)`:
a rotational part that needs no depth and a translational part that points away from the focus of expansion e
and scales with inverse depth. A car-mounted camera translates along its heading (a car does not slide
sideways), so e is the principal point; the camera is level (DSEC's mount), so the horizon is the principal row.

1. **Flow by contrast maximisation** (Gallego et al. 2018): the events of a 50 ms window in a cell of the image
   (or in a labelled box) are warped along a candidate flow to the window's centre; the flow that makes the
   warped image sharpest (the largest sum of squares of its bilinear vote) is the cell's flow, searched coarse to
   fine. The rotation w per frame is fitted to the background cells above the road (boxes masked) with one
   inverse depth per cell, pitch and roll held near zero by a prior.
2. **Speed and pitch from the road**: the road's events below the horizon are warped by the flow of the ground
   plane, `u = B(p) w + k (y - y_horizon) / f (p - e)`, and k = T_z / camera height with a correction of w's
   pitch rate are the two numbers that make them sharpest (contrast maximisation with a parametric flow field).
3. **The static prediction of a box**: its ground contact (box bottom) gives its inverse depth
   `rho = k (y_bottom - y_horizon) / f`, hence the flow of its centre and the rate at which its box grows if it
   stands still. Measured against that: the flow of its events (step 1) and the growth of its labelled box. A
   lead car at the ego's speed has almost no flow near e, but it does not grow as a static car at its distance
   would; a parked car close to the road has a large flow, but exactly the predicted one.

A track's evidence adds up over its frames: per channel (the flow residual along and across the radial direction,
the growth residual) the median residual over the track, over its uncertainty (a random part that shrinks with
the number of independent frames, a systematic part of the prediction that does not); the score is the length
of those three. A box's score is the same over a window of its track, so a track may start or stop moving.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from dsecmod.dsec.sequence import EVENT_HEIGHT, EVENT_WIDTH, Sequence
from dsecmod.errors import DsecmodError
from dsecmod.events.record import Events
from dsecmod.geometry.align import EventRectifier
from dsecmod.geometry.corners import table_corners
from dsecmod.jit import njit

Decision = str  # 'moving', 'static' or 'uncertain'
DECISIONS = ("moving", "static", "uncertain")


@dataclass(frozen=True)
class MotionConfig:
    """The estimator's settings (docs/labels.md explains each and how the defaults were chosen)."""

    window_ms: float = 50.0  # events around each frame time that measure flow
    cell_px: int = 64  # background flow is measured on a grid of cells this size
    max_cell_events: int = 600  # events per cell, per box and on the road, evenly subsampled above these
    max_box_events: int = 2000
    max_ground_events: int = 8_000
    max_window_events: int = 200_000  # a busier window is evenly thinned to this (memory stays flat)
    min_events: int = 120  # fewer: no flow measured in that cell or box; nor with fewer than min_density events
    min_density: float = 0.06  # per pixel (twice what background noise gives at night)
    hot_pixel_events: int = 25  # a pixel with more events than this in one window is hot: its events are dropped
    max_flow_px_s: float = 1200.0
    road_below_px: float = 30.0  # rows this far below the horizon are road: they give k, the cells above the rotation
    tilt_prior_cells: float = 10.0  # the cells' pitch and roll rates are held near zero with this many cells' weight
    max_pitch_correction: float = 0.1  # the road corrects the pitch rate by at most this (rad/s)
    omega_frames: int = 1  # the rotation is median-smoothed over this many frames on either side
    max_speed_per_height: float = 20.0  # k = T_z / camera height is searched from 0 to this (1/s)
    ground_min_gain: float = 1.2  # a frame's k counts when it sharpens the road this much over no motion ...
    k_frames: int = 5  # ... and k is the median of the frames that count within this many on either side
    flow_floor_px_s: float = 6.5  # flow uncertainty of one frame: this, plus flow_size_px2_s over the box size
    flow_size_px2_s: float = 165.0  # (few events pin a small box's flow loosely; measured on static boxes)
    growth_floor_s: float = 0.02  # box-growth uncertainty (1/s): this, plus label_noise_px over the box size and
    label_noise_px: float = 0.5  # the time span of the fit
    relative_error: float = 0.045  # systematic error of the static prediction (k, flat-ground depth)
    flow_frames_per_sample: float = 4.0  # frames per independent sample of the flow residual ...
    growth_frames_per_sample: float = 3.0  # ... and of the growth residual (fits overlap)
    growth_frames: int = 10  # box growth is fitted over this many frames on either side
    box_window_frames: int = 10  # a box's score is its track's over this many frames on either side
    threshold: float = 3.5  # score above which a track or a box moves
    uncertain_band: float = 0.1  # a track whose score is this close (log ratio) to the threshold is uncertain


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


@dataclass(frozen=True)
class TrackMotion:
    """The decision on one track: what the report lists per track."""

    track_id: int
    cls: str
    decision: Decision
    score: float  # the track's evidence of motion (moving above `threshold`), NaN without evidence
    confidence: float  # 0-1: margin from the threshold
    frames: int
    evidence_frames: int
    moving_frames: int
    why: str


@dataclass(frozen=True)
class MotionResult:
    """Per box (rows of the input table): its score (its track's evidence over a window), moving flag; per track
    the decision; per frame the ego-motion; the horizon row and speed-to-height ratios used."""

    table: np.ndarray  # the input table with `moving` decided
    score: NDArray[np.float64]  # per box, NaN without evidence
    tracks: list[TrackMotion]
    ego: list[EgoMotion | None]
    horizon_y: float
    speed_per_height: NDArray[np.float64]  # k = T_z / camera height per frame (1/s), NaN where unknown
    flow: NDArray[np.float64] = field(repr=False)  # per box: measured event flow (2), NaN where none
    predicted: NDArray[np.float64] = field(repr=False)  # per box: static prediction of the centre's flow


# ---------------------------------------------------------------------------------------------------- kernels


@njit(fastmath=True)
def _vote(image: np.ndarray, gx: float, gy: float) -> None:  # pragma: no cover - compiled
    """One event's bilinear vote at grid position (gx, gy); none outside the image."""
    h, w = image.shape
    ix = int(np.floor(gx))
    iy = int(np.floor(gy))
    if ix < 0 or iy < 0 or ix >= w - 1 or iy >= h - 1:
        return
    fx = gx - ix
    fy = gy - iy
    image[iy, ix] += (1 - fx) * (1 - fy)
    image[iy, ix + 1] += fx * (1 - fy)
    image[iy + 1, ix] += (1 - fx) * fy
    image[iy + 1, ix + 1] += fx * fy


@njit(fastmath=True)
def _sum_of_squares(image: np.ndarray) -> float:  # pragma: no cover - compiled
    """The contrast of a warped image: the sum of squares of its votes."""
    total = 0.0
    for r in range(image.shape[0]):
        for c in range(image.shape[1]):
            total += image[r, c] * image[r, c]
    return total


@njit(fastmath=True)
def _sharpness(
    x: np.ndarray,
    y: np.ndarray,
    t: np.ndarray,
    ux: float,
    uy: float,
    x0: float,
    y0: float,
    scale: float,
    image: np.ndarray,
) -> float:  # pragma: no cover - compiled
    """Sum of squares of the bilinear vote of events warped by flow (ux, uy) to t = 0, on a grid of `scale` px."""
    image[:] = 0.0
    for i in range(x.shape[0]):
        gx = (x[i] - ux * t[i] - x0) / scale
        gy = (y[i] - uy * t[i] - y0) / scale
        _vote(image, gx, gy)
    return _sum_of_squares(image)


@njit(fastmath=True)
def _best_flow(
    x: np.ndarray,
    y: np.ndarray,
    t: np.ndarray,
    x0: float,
    y0: float,
    width: float,
    height: float,
    centre_x: float,
    centre_y: float,
    half_range: float,
    span_s: float,
) -> tuple[float, float, float, float, float]:  # pragma: no cover - compiled
    """Contrast maximisation over flows within `half_range` of the centre flow, coarse to fine (grids of 16, 8, 4,
    2, 1 px): (ux, uy, coherence, nx, ny). Coherence (0-1) of the sharp image's structure tensor says how much of
    the flow is an edge's normal flow only (the aperture problem: 1 for one straight edge), (nx, ny) that normal."""
    margin = half_range * span_s / 2 + abs(centre_x) * span_s / 2 + abs(centre_y) * span_s / 2 + 16
    ox = x0 - margin
    oy = y0 - margin
    best_x = centre_x
    best_y = centre_y
    half = half_range
    image = np.zeros((1, 1))
    for level in range(6):  # grids of 16, 8, 4, 2, 1 px, a step of one grid cell at the window's ends, then half
        scale = max(16.0 / 2**level, 1.0)
        step = scale / span_s * (0.5 if level == 5 else 1.0)
        n = int(np.ceil(half / step - 1e-9))
        image = np.zeros((int((height + 2 * margin) / scale) + 2, int((width + 2 * margin) / scale) + 2))
        top = -1.0
        cx = best_x
        cy = best_y
        for a in range(-n, n + 1):
            for b in range(-n, n + 1):
                ux = cx + a * step
                uy = cy + b * step
                value = _sharpness(x, y, t, ux, uy, ox, oy, scale, image)
                if value > top:
                    top = value
                    best_x = ux
                    best_y = uy
        half = step
    _sharpness(x, y, t, best_x, best_y, ox, oy, 1.0, image)
    jxx = jyy = jxy = 0.0
    h, w = image.shape
    for r in range(2, h - 2):  # gradients of the 3x3 box-blurred image
        for c in range(2, w - 2):
            gx = 0.0
            gy = 0.0
            for d in range(-1, 2):
                gx += image[r + d, c + 2] + image[r + d, c + 1] - image[r + d, c - 1] - image[r + d, c - 2]
                gy += image[r + 2, c + d] + image[r + 1, c + d] - image[r - 1, c + d] - image[r - 2, c + d]
            jxx += gx * gx
            jyy += gy * gy
            jxy += gx * gy
    trace = jxx + jyy
    if trace <= 0:
        return best_x, best_y, 0.0, 1.0, 0.0
    gap = np.sqrt((jxx - jyy) ** 2 + 4 * jxy * jxy)
    angle = 0.5 * np.arctan2(2 * jxy, jxx - jyy)  # the dominant gradient direction: the edge's normal
    return best_x, best_y, gap / trace, np.cos(angle), np.sin(angle)


@njit(fastmath=True)
def _ground_sharpness(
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
        _vote(image, gx, gy)
    return _sum_of_squares(image)


@njit(fastmath=True)
def _best_ground_motion(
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
    y0 = horizon - 10.0
    image = np.zeros((int(EVENT_HEIGHT - y0) + 20, EVENT_WIDTH + 2))

    def sharpness(k: float, pitch: float) -> float:
        return _ground_sharpness(x, y, t, rot_x, rot_y, pitch_x, pitch_y, pitch, k, horizon, focal, cx, cy, image, y0)

    k, pitch, top = 0.0, 0.0, -1.0
    for j in range(21):
        value = sharpness(j * k_max / 20, 0.0)
        if value > top:
            top, k = value, j * k_max / 20
    step_k, step_pitch = k_max / 40, pitch_max / 4
    for _ in range(4):  # the two trade along a diagonal (both steepen the road's flow downwards): pattern search
        for _ in range(8):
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
    return k, pitch, top / max(sharpness(0.0, pitch), 1e-9)


# ------------------------------------------------------------------------------------------------- geometry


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
    tilt_prior_cells: float,
    iterations: int = 30,
) -> tuple[np.ndarray, np.ndarray]:
    """(omega, rho per cell) explaining the cells' flows as one rigid motion of a static world with its focus of
    expansion at `foe`, by alternating least squares with Huber weights; pitch and roll rates are held near zero
    with the weight of `tilt_prior_cells` cells (a car yaws; it pitches and rolls only on its springs)."""
    basis = rotational_basis(cell_xy[:, 0], cell_xy[:, 1], focal, cx, cy)
    away = cell_xy - foe
    reach = np.maximum(np.sum(away**2, axis=1), 1.0)
    ridge = np.diag(np.array([tilt_prior_cells, 1e-4, tilt_prior_cells]) * focal**2)
    omega, robust, rho = np.zeros(3), np.ones(len(flow)), np.zeros(len(flow))
    design = basis.reshape(-1, 3)
    for _ in range(iterations):
        rho = np.clip(np.sum((flow - basis @ omega) * away, axis=1) / reach, 0.0, None)
        w = np.repeat(weight * robust, 2)
        target = (flow - rho[:, None] * away).reshape(-1)
        omega = np.linalg.solve(design.T @ (design * w[:, None]) + ridge, design.T @ (target * w))
        residual = np.linalg.norm(flow - basis @ omega - rho[:, None] * away, axis=1)
        scale = max(1.4826 * float(np.median(residual)), 5.0)
        robust = np.minimum(1.0, 1.5 * scale / np.maximum(residual, 1e-9))
    return omega, rho


# ------------------------------------------------------------------------------------------------ the sequence


@dataclass(frozen=True)
class _FrameMeasure:
    """What one frame's events say: its ego-motion (None when the world is still) and its boxes' event flows."""

    ego: EgoMotion | None
    box_flow: np.ndarray  # (n, 2), NaN where the box had too few events
    box_normal: np.ndarray  # (n, 3): coherence and the edge normal of the box's sharp image


def _enough(n: int, area: float, config: MotionConfig) -> bool:
    """Enough events to measure a flow, and denser than background noise could make them (at night about 0.03
    events per pixel in 50 ms)."""
    return n >= config.min_events and n >= config.min_density * area


def _subsample(index: np.ndarray, limit: int) -> np.ndarray:
    return index if len(index) <= limit else index[np.linspace(0, len(index) - 1, limit).astype(np.int64)]


def _measure_frame(
    x: np.ndarray,
    y: np.ndarray,
    t: np.ndarray,
    stride: int,
    boxes: np.ndarray,
    previous: EgoMotion | None,
    intrinsics: tuple[float, float, float],
    config: MotionConfig,
) -> _FrameMeasure:
    focal, cx, cy = intrinsics
    foe = np.array([cx, cy])
    span = config.window_ms / 1e3
    # rectified events sit on whole pixels: undithered, the zero flow keeps every vote on one grid point and wins
    dither = np.random.default_rng(len(x)).uniform(-0.5, 0.5, (2, len(x)))
    xf, yf = x + dither[0], y + dither[1]
    covered = np.zeros((EVENT_HEIGHT, EVENT_WIDTH), bool)
    for x1, y1, x2, y2 in boxes:
        covered[max(int(y1) - 4, 0) : int(y2) + 5, max(int(x1) - 4, 0) : int(x2) + 5] = True
    background = ~covered[y, x]
    cell = config.cell_px
    cols = -(-EVENT_WIDTH // cell)
    cell_of = (y // cell).astype(np.int64) * cols + x // cell
    keys = np.where(background, cell_of, -1).astype(np.int16)  # few cells: a stable sort of int16 is a radix sort
    order = np.argsort(keys, kind="stable")
    ids = keys[order]
    starts = np.searchsorted(ids, np.arange(cols * -(-EVENT_HEIGHT // cell) + 1))
    centres, flows, weights = [], [], []
    for c in range(len(starts) - 1):
        idx = _subsample(order[starts[c] : starts[c + 1]], config.max_cell_events)
        if not _enough((starts[c + 1] - starts[c]) * stride, float(cell * cell), config):
            continue
        centre = np.array([xf[idx].mean(), yf[idx].mean()])
        if centre[1] > cy + config.road_below_px:  # the road's fast, blurred, aliased texture misleads the fit
            continue
        guess, half = np.zeros(2), config.max_flow_px_s
        if previous is not None:
            guess = rotational_basis(centre[:1], centre[1:], focal, cx, cy)[0] @ previous.omega + _nearest_rho(
                previous, centre
            ) * (centre - foe)
            half = 300.0
        x0, y0 = float(c % cols * cell), float(c // cols * cell)
        ux, uy, coherence, _, _ = _best_flow(
            xf[idx], yf[idx], t[idx], x0, y0, float(cell), float(cell), float(guess[0]), float(guess[1]), half, span
        )
        centres.append(centre)
        flows.append((ux, uy))
        weights.append(1.0 - coherence)  # an edge's cell pins down its normal flow only
    ego = None
    if len(centres) >= 4:
        xy = np.array(centres)
        omega, rho = fit_ego_motion(xy, np.array(flows), np.array(weights), focal, cx, cy, foe, config.tilt_prior_cells)
        road = background & (y > cy + config.road_below_px)
        k, pitch, gain = _ground_motion(xf, yf, t, road, omega, intrinsics, config)
        ego = EgoMotion(omega + np.array([pitch, 0.0, 0.0]), xy, rho, k, gain)
    box_flow = np.full((len(boxes), 2), np.nan)
    box_normal = np.full((len(boxes), 3), np.nan)  # coherence, nx, ny
    for i, (x1, y1, x2, y2) in enumerate(boxes):
        # the whole box: an object's strongest edges are its outline
        inside = np.flatnonzero((xf >= x1) & (xf < x2) & (yf >= y1) & (yf < y2))
        idx = _subsample(inside, config.max_box_events)
        if _enough(len(inside) * stride, float((x2 - x1) * (y2 - y1)), config):
            ux, uy, coherence, nx, ny = _best_flow(
                xf[idx],
                yf[idx],
                t[idx],
                float(x1),
                float(y1),
                float(x2 - x1),
                float(y2 - y1),
                0.0,
                0.0,
                config.max_flow_px_s,
                span,
            )
            box_flow[i] = ux, uy
            box_normal[i] = coherence, nx, ny
    return _FrameMeasure(ego, box_flow, box_normal)


def _ground_motion(
    xf: np.ndarray,
    yf: np.ndarray,
    t: np.ndarray,
    road: np.ndarray,
    omega: np.ndarray,
    intrinsics: tuple[float, float, float],
    config: MotionConfig,
) -> tuple[float, float, float]:
    """(k, pitch correction, gain) from the background events below the horizon (the road); with too few of them
    k and gain are NaN and the pitch is left as it is. The road's known depth pins down the pitch rate better than
    the cells do (a car pitches on its springs at 1-3 Hz: the cells' fit is held near zero)."""
    focal, cx, cy = intrinsics
    idx = _subsample(np.flatnonzero(road), config.max_ground_events)
    if len(idx) < config.min_events:
        return float("nan"), 0.0, float("nan")
    basis = rotational_basis(xf[idx], yf[idx], focal, cx, cy)
    rotation = basis @ omega
    k, pitch, gain = _best_ground_motion(
        xf[idx],
        yf[idx],
        t[idx],
        np.ascontiguousarray(rotation[:, 0]),
        np.ascontiguousarray(rotation[:, 1]),
        np.ascontiguousarray(basis[:, 0, 0]),
        np.ascontiguousarray(basis[:, 1, 0]),
        cy,
        focal,
        cx,
        cy,
        config.max_speed_per_height,
        config.max_pitch_correction,
    )
    return float(k), float(pitch), float(gain)


def _nearest_rho(ego: EgoMotion, point: np.ndarray) -> float:
    return float(ego.cell_rho[np.argmin(np.sum((ego.cell_xy - point) ** 2, axis=1))])


@dataclass(frozen=True)
class MotionMeasurement:
    """What the events say, before any threshold: per box its event flow (NaN where too few events) and how much
    of it is an edge's normal flow, per frame the ego-motion (None where the world is still or unseen), the
    intrinsics and frame times."""

    flow: np.ndarray
    normal: np.ndarray  # per box: coherence and edge normal of its flow (NaN where no flow)
    ego: list[EgoMotion | None]
    intrinsics: tuple[float, float, float]
    timestamps_us: np.ndarray


def measure_motion(seq: Sequence, table: np.ndarray, config: MotionConfig, progress: bool = False) -> MotionMeasurement:
    """One pass over the events of the frames that hold boxes: ego-motion and the boxes' event flows."""
    timing = seq.frame_timing
    fx, fy, cx, cy = seq.calibration.event_rect.camera_matrix
    intrinsics = (0.5 * (fx + fy), cx, cy)
    rectifier = EventRectifier.create(seq.rectify_map, "rectified")
    boxes = table_corners(table)
    frame = table["frame"].astype(np.int64)
    bad = (frame < 0) | (frame >= timing.n_frames)
    if bad.any():
        raise DsecmodError(
            f"{int(bad.sum())} boxes name frames outside the sequence's {timing.n_frames}",
            seq.path,
            "give the labels of this sequence",
        )
    flow = np.full((len(table), 2), np.nan)
    normal = np.full((len(table), 3), np.nan)
    ego: list[EgoMotion | None] = [None] * timing.n_frames
    half_us = int(round(config.window_ms * 500))
    previous: EgoMotion | None = None
    with seq.events() as stream:
        for f in tqdm(
            np.unique(frame), desc=f"motion {seq.path.name}", unit="frame", disable=not progress, mininterval=0.5
        ):
            t_f = int(timing.timestamps_us[f])
            window = stream.window(t_f - half_us, t_f + half_us)
            stride = max(1, -(-len(window) // config.max_window_events))  # bounded memory in the busiest window
            events, _ = rectifier.rectify(
                Events(window.x[::stride], window.y[::stride], window.p[::stride], window.t[::stride])
            )
            flat = events.y.astype(np.int32) * EVENT_WIDTH + events.x
            hot = np.bincount(flat, minlength=EVENT_WIDTH * EVENT_HEIGHT)[flat] * stride > config.hot_pixel_events
            x, y = events.x[~hot].astype(np.int32), events.y[~hot].astype(np.int32)
            t = (events.t[~hot] - t_f) / 1e6
            rows = np.flatnonzero(frame == f)
            measure = _measure_frame(x, y, t, stride, boxes[rows], previous, intrinsics, config)
            flow[rows], normal[rows] = measure.box_flow, measure.box_normal
            ego[f] = previous = measure.ego
    return MotionMeasurement(flow, normal, ego, intrinsics, timing.timestamps_us.copy())


def estimate_motion(
    seq: Sequence, table: np.ndarray, config: MotionConfig | None = None, progress: bool = False
) -> MotionResult:
    """Decide per box and per track of `table` (canonical labels of `seq`, rectified event frame) whether it moves."""
    config = config or MotionConfig()
    return decide_motion(measure_motion(seq, table, config, progress), table, config)


def decide_motion(measurement: MotionMeasurement, table: np.ndarray, config: MotionConfig) -> MotionResult:
    """The decisions from what `measure_motion` measured (cheap: thresholds can be tried without the events)."""
    focal, cx, cy = measurement.intrinsics
    horizon = cy  # a level camera (DSEC's mount): the horizon of flat ground is the principal row
    frame = table["frame"].astype(np.int64)
    ego = measurement.ego
    k = _speed_per_height(ego, config)
    omega = _smoothed_rotation(ego, config.omega_frames)
    boxes = table_corners(table)
    n = len(table)
    centre = np.stack([(boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2], axis=1)
    foe = np.array([cx, horizon])
    rho = k[frame] * np.clip(boxes[:, 3] - horizon, 0.0, None) / focal  # inverse time to contact if static
    rotation = np.einsum("nij,nj->ni", rotational_basis(centre[:, 0], centre[:, 1], focal, cx, cy), omega[frame])
    translation = rho[:, None] * (centre - foe)
    predicted = rotation + translation
    growth, span = _box_growth(table, boxes, measurement.timestamps_us[frame] / 1e6, config)
    channels = _residuals(
        measurement.flow - predicted,
        measurement.normal,
        centre - foe,
        translation,
        growth - rho,
        rho,
        boxes,
        span,
        config,
    )
    score = np.full(n, np.nan)
    out = table.copy()
    tracks: list[TrackMotion] = []
    track_ids = table["track_id"]
    for tid in np.unique(track_ids):
        rows = np.flatnonzero(track_ids == tid)
        rows = rows[np.argsort(frame[rows], kind="stable")]
        for j, r in enumerate(rows):
            window = rows[max(j - config.box_window_frames, 0) : j + config.box_window_frames + 1]
            score[r] = _evidence(channels, window)[0]
        track = _track_decision(
            int(tid),
            str(table["class"][rows[0]]),
            channels,
            rows,
            score,
            measurement.flow,
            predicted,
            growth,
            rho,
            config,
        )
        tracks.append(track)
        known = np.isfinite(score[rows])
        fallback = {"moving": 1, "static": 0}.get(track.decision)
        unknown = table["moving"][rows] if fallback is None else fallback  # uncertain: the input's flag stands
        out["moving"][rows] = np.where(known, score[rows] > config.threshold, unknown).astype(np.uint8)
    return MotionResult(out, score, tracks, ego, horizon, k, measurement.flow, predicted)


def _speed_per_height(ego: list[EgoMotion | None], config: MotionConfig) -> np.ndarray:
    """k = T_z / camera height per frame: the median of the road's k over the frames within k_frames whose road
    it sharpened by ground_min_gain (speed changes slowly; a frame whose road is textureless or hidden does not
    count); 0 where the world is still; interpolated between known frames."""
    measured = np.array([e.ground_k if e is not None else np.nan for e in ego])
    gain = np.array([e.ground_gain if e is not None else np.nan for e in ego])
    good = np.flatnonzero(np.isfinite(measured) & (gain >= config.ground_min_gain))
    k = np.full(len(ego), np.nan)
    for f, e in enumerate(ego):
        if e is None:
            k[f] = 0.0
            continue
        near = good[np.abs(good - f) <= config.k_frames]
        if len(near):
            k[f] = float(np.median(measured[near]))
    known = np.flatnonzero(np.isfinite(k))
    return np.interp(np.arange(len(ego)), known, k[known]) if len(known) else k


def _smoothed_rotation(ego: list[EgoMotion | None], frames: int) -> np.ndarray:
    """(n_frames, 3): each frame's rotation, median over `frames` on either side (0 where the world is still)."""
    omega = np.array([e.omega if e is not None else (np.nan,) * 3 for e in ego]).reshape(-1, 3)
    out = np.zeros_like(omega)
    for f in range(len(ego)):
        near = omega[max(f - frames, 0) : f + frames + 1]
        if ego[f] is not None:
            out[f] = np.nanmedian(near, axis=0)
    return out


@dataclass(frozen=True)
class _Channels:
    """Per box and per evidence channel (flow along the radial direction, flow across it, box growth): the
    residual against the static prediction, its random uncertainty (one frame) and its systematic one."""

    residual: np.ndarray  # (n, 3), NaN where not measured
    random: np.ndarray
    systematic: np.ndarray
    per_sample: tuple[float, float, float]  # frames per independent sample of each channel


def _residuals(
    flow_residual: np.ndarray,
    normal: np.ndarray,
    radial: np.ndarray,
    translation: np.ndarray,
    growth_residual: np.ndarray,
    rho: np.ndarray,
    boxes: np.ndarray,
    span: np.ndarray,
    config: MotionConfig,
) -> _Channels:
    """The three channels. An error of depth or of k scales the translational flow, so it moves the prediction
    along the radial direction (away from the foe) only: the systematic part widens that component, not the one
    across it. Along a straight edge the events do not say the flow (the aperture problem): that part of the
    residual is scaled by 1 - coherence."""
    radial = radial / np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-9)
    residual = _aperture_residual_vector(flow_residual, normal)
    along = np.sum(residual * radial, axis=1)
    across = residual[:, 0] * -radial[:, 1] + residual[:, 1] * radial[:, 0]
    size = np.sqrt(np.clip((boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1]), 1.0, None))
    floor = config.flow_floor_px_s + config.flow_size_px2_s / size
    growth_random = config.growth_floor_s + config.label_noise_px / (size * np.maximum(span, 1e-3))
    zero = np.zeros(len(boxes))
    return _Channels(
        np.stack([along, across, growth_residual], axis=1),
        np.stack([floor, floor, growth_random], axis=1),
        np.stack(
            [config.relative_error * np.linalg.norm(translation, axis=1), zero, config.relative_error * rho], axis=1
        ),
        (config.flow_frames_per_sample, config.flow_frames_per_sample, config.growth_frames_per_sample),
    )


def _evidence(channels: _Channels, rows: np.ndarray) -> tuple[float, np.ndarray, int]:
    """(score, per-channel z, frames with evidence) of a set of boxes: per channel the median residual over its
    uncertainty, `sqrt(random^2 / independent samples + systematic^2)`; the score is the length of the z's."""
    z = np.full(3, np.nan)
    residual = channels.residual[rows]
    for c in range(3):
        ok = np.isfinite(residual[:, c])
        if not ok.any():
            continue
        samples = max(ok.sum() / channels.per_sample[c], 1.0)
        sigma = np.hypot(
            np.median(channels.random[rows][ok, c]) / np.sqrt(samples), np.median(channels.systematic[rows][ok, c])
        )
        z[c] = float(np.median(residual[ok, c])) / sigma
    frames = int(np.isfinite(residual).any(axis=1).sum())
    score = float(np.sqrt(np.nansum(z**2))) if np.isfinite(z).any() else float("nan")
    return score, z, frames


def _box_growth(
    table: np.ndarray, boxes: np.ndarray, times_s: np.ndarray, config: MotionConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Per box (`times_s` per box): the growth rate d log(size)/dt of its track's boxes (least squares over
    +-growth_frames, boxes clear of the image border only) and the time span it was fitted over; NaN where fewer
    than 3 boxes."""
    size = np.sqrt(np.clip(boxes[:, 2] - boxes[:, 0], 1e-3, None) * np.clip(boxes[:, 3] - boxes[:, 1], 1e-3, None))
    clear = (boxes[:, 0] > 2) & (boxes[:, 1] > 2) & (boxes[:, 2] < EVENT_WIDTH - 2) & (boxes[:, 3] < EVENT_HEIGHT - 2)
    growth, span = np.full(len(table), np.nan), np.zeros(len(table))
    frame, track = table["frame"].astype(np.int64), table["track_id"].astype(np.int64)
    for tid in np.unique(track):
        rows = np.flatnonzero(track == tid)
        rows = rows[np.argsort(frame[rows], kind="stable")]
        for j, r in enumerate(rows):
            near = rows[max(j - config.growth_frames, 0) : j + config.growth_frames + 1]
            near = near[clear[near] & (np.abs(frame[near] - frame[r]) <= config.growth_frames)]
            if len(near) < 3:
                continue
            ts = times_s[near] - times_s[near].mean()
            if np.ptp(ts) <= 0:
                continue
            growth[r] = float(np.sum(ts * (np.log(size[near]) - np.log(size[near]).mean())) / np.sum(ts**2))
            span[r] = float(np.ptp(ts))
    return growth, span


def _aperture_residual_vector(residual: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """A flow residual with its component along an edge scaled by 1 - coherence: along a straight edge the events
    do not say the flow."""
    coherence, n = normal[:, :1], normal[:, 1:]
    along_normal = np.sum(residual * n, axis=1, keepdims=True) * n
    scaled: np.ndarray = along_normal + (1 - coherence) * (residual - along_normal)
    return scaled


def _track_decision(
    tid: int,
    cls: str,
    channels: _Channels,
    rows: np.ndarray,
    box_score: np.ndarray,
    flow: np.ndarray,
    predicted: np.ndarray,
    growth: np.ndarray,
    rho: np.ndarray,
    config: MotionConfig,
) -> TrackMotion:
    score, z, n_evidence = _evidence(channels, rows)
    moving_frames = int(np.sum(np.nan_to_num(box_score[rows], nan=-1.0) > config.threshold))
    if n_evidence == 0:
        return TrackMotion(
            tid,
            cls,
            "uncertain",
            float("nan"),
            0.0,
            len(rows),
            0,
            moving_frames,
            "no frame with enough events or box growth to measure",
        )
    margin = abs(np.log(max(score, 1e-6) / config.threshold))
    decision = "uncertain" if margin < config.uncertain_band else ("moving" if score > config.threshold else "static")
    confidence = float(np.clip(margin / np.log(3.0), 0.0, 1.0))
    measured = rows[np.isfinite(flow[rows, 0]) & np.isfinite(predicted[rows, 0])]
    grown = rows[np.isfinite(growth[rows]) & np.isfinite(rho[rows])]
    parts = []
    if len(measured):
        parts.append(
            f"event flow {np.median(np.linalg.norm(flow[measured], axis=1)):.0f} px/s vs "
            f"{np.median(np.linalg.norm(predicted[measured], axis=1)):.0f} if static "
            f"(off by {np.median(np.linalg.norm(flow[measured] - predicted[measured], axis=1)):.0f})"
        )
    if len(grown):
        parts.append(f"box growth {np.median(growth[grown]):+.2f}/s vs {np.median(rho[grown]):+.2f} if static")
    evidence = ", ".join(
        f"{name} {value:+.1f}" for name, value in zip(("along", "across", "growth"), z) if np.isfinite(value)
    )
    why = "; ".join(parts) + f"; z {evidence}; {n_evidence} of {len(rows)} frames"
    return TrackMotion(tid, cls, decision, score, confidence, len(rows), n_evidence, moving_frames, why)
