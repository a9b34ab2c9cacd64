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

Steps 1 and 2, and each box's event flow, are measured by `dsecmod.egomotion` (`measure_motion`); this module
makes the static predictions and the decisions. A track's evidence adds up over its frames: per channel (the flow
residual along and across the radial direction, the growth residual) the median residual over the track, over its
uncertainty (a random part that shrinks with the number of independent frames, a systematic part of the
prediction that does not); the score is the length of those three. A box's score is the same over a window of its
track, so a track may start or stop moving.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from dsecmod.dsec.sequence import EVENT_HEIGHT, EVENT_WIDTH, Sequence
from dsecmod.egomotion import (
    EgoMotion,
    MotionMeasurement,
    measure_motion,
    rotational_basis,
    smoothed_rotation,
    speed_per_height,
)
from dsecmod.egomotion.ego import ROTATION_SMOOTHING_FRAMES, TILT_PRIOR_CELLS
from dsecmod.egomotion.measure import (
    CELL_PX,
    FLOW_SEARCH_PX_S,
    HOT_PIXEL_EVENTS,
    MAX_BOX_EVENTS,
    MAX_CELL_EVENTS,
    MAX_GROUND_EVENTS,
    MAX_WINDOW_EVENTS,
    MIN_DENSITY_PER_PX,
    MIN_EVENTS,
    ROAD_BELOW_HORIZON_PX,
    WINDOW_MS,
)
from dsecmod.egomotion.road import (
    GROUND_MIN_GAIN,
    PITCH_CORRECTION_MAX_RAD_S,
    SPEED_PER_HEIGHT_MAX_PER_S,
    SPEED_SMOOTHING_FRAMES,
)
from dsecmod.geometry.corners import table_corners

Decision = str  # 'moving', 'static' or 'uncertain'
DECISIONS = ("moving", "static", "uncertain")


@dataclass(frozen=True)
class MotionConfig:
    """The estimator's settings (docs/labels.md explains each and how the defaults were chosen): the measurement's
    (defaults: `dsecmod.egomotion`'s constants), then the decisions'."""

    # the measurement's (dsecmod.egomotion; its constants say what each is)
    window_ms: float = WINDOW_MS
    cell_px: int = CELL_PX
    max_cell_events: int = MAX_CELL_EVENTS
    max_box_events: int = MAX_BOX_EVENTS
    max_ground_events: int = MAX_GROUND_EVENTS
    max_window_events: int = MAX_WINDOW_EVENTS
    min_events: int = MIN_EVENTS
    min_density: float = MIN_DENSITY_PER_PX
    hot_pixel_events: int = HOT_PIXEL_EVENTS
    max_flow_px_s: float = FLOW_SEARCH_PX_S
    road_below_px: float = ROAD_BELOW_HORIZON_PX
    tilt_prior_cells: float = TILT_PRIOR_CELLS
    max_pitch_correction: float = PITCH_CORRECTION_MAX_RAD_S
    omega_frames: int = ROTATION_SMOOTHING_FRAMES  # the ego-motion's smoothing over frames (decide_motion)
    max_speed_per_height: float = SPEED_PER_HEIGHT_MAX_PER_S
    ground_min_gain: float = GROUND_MIN_GAIN
    k_frames: int = SPEED_SMOOTHING_FRAMES
    # the decisions'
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
    k = speed_per_height(ego, config.ground_min_gain, config.k_frames)
    omega = smoothed_rotation(ego, config.omega_frames)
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
