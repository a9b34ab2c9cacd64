"""One pass over a sequence's events: per frame that holds boxes, the ego-motion and each box's event flow.

Per frame, the events of a short window are rectified and hot pixels dropped. The background (boxes masked) is cut
into cells; each cell above the road gets its flow by contrast maximisation and the rotation is fitted to them
(`ego`); the road below the horizon gives the speed-to-height ratio and the pitch correction (`road`); each box
gets the flow of its own events. Nothing here decides anything: `dsecmod.labels.motion` does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from tqdm import tqdm

from dsecmod.dsec.sequence import EVENT_HEIGHT, EVENT_WIDTH, Sequence
from dsecmod.egomotion.contrast import best_flow
from dsecmod.egomotion.ego import EgoMotion, fit_ego_motion, rotational_basis
from dsecmod.egomotion.road import ground_motion
from dsecmod.errors import DsecmodError
from dsecmod.events.record import Events
from dsecmod.geometry.align import EventRectifier
from dsecmod.geometry.corners import table_corners

WINDOW_MS = 50.0  # events around each frame time that measure flow
CELL_PX = 64  # background flow is measured on a grid of cells this size
MAX_CELL_EVENTS = 600  # events per cell, per box and on the road, evenly subsampled above these
MAX_BOX_EVENTS = 2000
MAX_GROUND_EVENTS = 8_000
MAX_WINDOW_EVENTS = 200_000  # a busier window is evenly thinned to this (memory stays flat)
MIN_EVENTS = 120  # fewer: no flow measured in that cell or box; nor with fewer than MIN_DENSITY_PER_PX events
MIN_DENSITY_PER_PX = 0.06  # twice what background noise gives at night (about 0.03 per pixel in 50 ms)
HOT_PIXEL_EVENTS = 25  # a pixel with more events than this in one window is hot: its events are dropped
FLOW_SEARCH_PX_S = 1200.0  # a flow is searched within this of zero (a box's, or a cell's without a previous frame)
TRACKED_FLOW_SEARCH_PX_S = 300.0  # a cell's flow is searched within this of the previous frame's prediction
ROAD_BELOW_HORIZON_PX = 30.0  # rows this far below the horizon are road: they give k, the cells above the rotation
BOX_MASK_MARGIN_PX = 4  # the background leaves out the boxes grown by this
MIN_CELLS = 4  # fewer cells with a flow: no ego-motion that frame (the world is still or unseen)
DITHER_PX = 0.5  # rectified events are spread uniformly this far either side of their pixel


class MeasureSettings(Protocol):
    """The settings the measurement reads (`dsecmod.labels.motion.MotionConfig` has them all; the module constants
    here are their defaults)."""

    @property
    def window_ms(self) -> float: ...
    @property
    def cell_px(self) -> int: ...
    @property
    def max_cell_events(self) -> int: ...
    @property
    def max_box_events(self) -> int: ...
    @property
    def max_ground_events(self) -> int: ...
    @property
    def max_window_events(self) -> int: ...
    @property
    def min_events(self) -> int: ...
    @property
    def min_density(self) -> float: ...
    @property
    def hot_pixel_events(self) -> int: ...
    @property
    def max_flow_px_s(self) -> float: ...
    @property
    def road_below_px(self) -> float: ...
    @property
    def tilt_prior_cells(self) -> float: ...
    @property
    def max_pitch_correction(self) -> float: ...
    @property
    def max_speed_per_height(self) -> float: ...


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


@dataclass(frozen=True)
class _FrameMeasure:
    """What one frame's events say: its ego-motion (None when the world is still) and its boxes' event flows."""

    ego: EgoMotion | None
    box_flow: np.ndarray  # (n, 2), NaN where the box had too few events
    box_normal: np.ndarray  # (n, 3): coherence and the edge normal of the box's sharp image


def _enough(n: int, area: float, config: MeasureSettings) -> bool:
    """Enough events to measure a flow, and denser than background noise could make them (at night about 0.03
    events per pixel in 50 ms)."""
    return n >= config.min_events and n >= config.min_density * area


def _subsample(index: np.ndarray, limit: int) -> np.ndarray:
    return index if len(index) <= limit else index[np.linspace(0, len(index) - 1, limit).astype(np.int64)]


def _nearest_rho(ego: EgoMotion, point: np.ndarray) -> float:
    return float(ego.cell_rho[np.argmin(np.sum((ego.cell_xy - point) ** 2, axis=1))])


def _measure_frame(
    x: np.ndarray,
    y: np.ndarray,
    t: np.ndarray,
    stride: int,
    boxes: np.ndarray,
    previous: EgoMotion | None,
    intrinsics: tuple[float, float, float],
    config: MeasureSettings,
) -> _FrameMeasure:
    focal, cx, cy = intrinsics
    foe = np.array([cx, cy])
    span = config.window_ms / 1e3
    # rectified events sit on whole pixels: undithered, the zero flow keeps every vote on one grid point and wins
    dither = np.random.default_rng(len(x)).uniform(-DITHER_PX, DITHER_PX, (2, len(x)))
    xf, yf = x + dither[0], y + dither[1]
    covered = np.zeros((EVENT_HEIGHT, EVENT_WIDTH), bool)
    margin = BOX_MASK_MARGIN_PX
    for x1, y1, x2, y2 in boxes:
        covered[max(int(y1) - margin, 0) : int(y2) + margin + 1, max(int(x1) - margin, 0) : int(x2) + margin + 1] = True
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
            half = TRACKED_FLOW_SEARCH_PX_S
        x0, y0 = float(c % cols * cell), float(c // cols * cell)
        ux, uy, coherence, _, _ = best_flow(
            xf[idx], yf[idx], t[idx], x0, y0, float(cell), float(cell), float(guess[0]), float(guess[1]), half, span
        )
        centres.append(centre)
        flows.append((ux, uy))
        weights.append(1.0 - coherence)  # an edge's cell pins down its normal flow only
    ego = None
    if len(centres) >= MIN_CELLS:
        xy = np.array(centres)
        omega, rho = fit_ego_motion(xy, np.array(flows), np.array(weights), focal, cx, cy, foe, config.tilt_prior_cells)
        road = background & (y > cy + config.road_below_px)
        k, pitch, gain = _road_motion(xf, yf, t, road, omega, intrinsics, config)
        ego = EgoMotion(omega + np.array([pitch, 0.0, 0.0]), xy, rho, k, gain)
    box_flow = np.full((len(boxes), 2), np.nan)
    box_normal = np.full((len(boxes), 3), np.nan)  # coherence, nx, ny
    for i, (x1, y1, x2, y2) in enumerate(boxes):
        # the whole box: an object's strongest edges are its outline
        inside = np.flatnonzero((xf >= x1) & (xf < x2) & (yf >= y1) & (yf < y2))
        idx = _subsample(inside, config.max_box_events)
        if _enough(len(inside) * stride, float((x2 - x1) * (y2 - y1)), config):
            ux, uy, coherence, nx, ny = best_flow(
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


def _road_motion(
    xf: np.ndarray,
    yf: np.ndarray,
    t: np.ndarray,
    road: np.ndarray,
    omega: np.ndarray,
    intrinsics: tuple[float, float, float],
    config: MeasureSettings,
) -> tuple[float, float, float]:
    """(k, pitch correction, gain) from the background events below the horizon (the road); with too few of them
    k and gain are NaN and the pitch is left as it is."""
    idx = _subsample(np.flatnonzero(road), config.max_ground_events)
    if len(idx) < config.min_events:
        return float("nan"), 0.0, float("nan")
    return ground_motion(
        xf[idx], yf[idx], t[idx], omega, intrinsics, config.max_speed_per_height, config.max_pitch_correction
    )


def measure_motion(
    seq: Sequence, table: np.ndarray, config: MeasureSettings, progress: bool = False
) -> MotionMeasurement:
    """One pass over the events of the frames that hold boxes (`table`: canonical labels of `seq`, rectified event
    frame): ego-motion and the boxes' event flows."""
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
