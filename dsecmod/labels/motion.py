"""Moving or static, decided from the events: ego-motion from the background, then a test per box and per track.

A static point's image flow under camera motion (rotation w, translation T) is `u = B(p) w + (T_z / Z)(p - e)`:
a rotational part that needs no depth and a translational part that points away from the focus of expansion e
and scales with inverse depth. Three steps:

1. **Flow by contrast maximisation** (Gallego et al. 2018): the events of a 50 ms window in a cell of the image
   are warped along a candidate flow to the window's centre; the flow that makes the warped image sharpest (the
   largest sum of squares of its bilinear vote) is the cell's flow. Coarse-to-fine over a grid of flows; the same
   kernel measures the flow of the events inside each labelled box.
2. **Ego-motion** per frame from the background cells (boxes masked): w, e and one inverse depth per cell by
   alternating robust least squares. The depth-free constraint is that derotated flow points away from e. The
   speed-to-height ratio k = T_z / h comes from the ground: a cell below the horizon is at most as far as the road
   under it, so k follows from `rho_cell * f / (y - y_horizon)` of those cells; the camera is taken as level (DSEC
   mounts it so), so the horizon is the principal row.
3. **The static prediction of a box**: its ground contact (box bottom) gives its inverse depth
   `rho = k (y_bottom - y_horizon) / f`, hence the flow of its centre and the rate at which its box grows if it
   stands still. Measured against that: the flow of its events (step 1) and the growth of its labelled box. A
   lead car at the ego's speed has almost no flow near e, but it does not grow as a static car at its distance
   would; a parked car close to the road has a large flow, but exactly the predicted one.

Per box the two residuals, each over its uncertainty, give a score z (about 0-1 for static boxes); a track's boxes
are smoothed over a few frames so that a track can start or stop moving; the track's decision is from the median
score of the frames with evidence, `uncertain` near the threshold or with too little evidence.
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
    max_cell_events: int = 600  # events per cell and per box, evenly subsampled above this
    max_box_events: int = 2000
    max_window_events: int = 200_000  # a busier window is evenly thinned to this (memory stays flat)
    min_events: int = 120  # fewer: no flow measured in that cell or box; nor with fewer than min_density events
    min_density: float = 0.06  # per pixel (twice what background noise gives at night)
    hot_pixel_events: int = 25  # a pixel with more events than this in one window is hot: its events are dropped
    max_flow_px_s: float = 1200.0
    flow_floor_px_s: float = 12.0  # flow uncertainty: this, plus flow_size_px2_s over the box size (few events in a
    flow_size_px2_s: float = 300.0  # small box pin its flow down loosely), plus relative_error of the prediction
    growth_floor_s: float = 0.04  # box-growth uncertainty (1/s): this, plus label_noise_px over the box size and
    label_noise_px: float = 1.0  # the time span of the fit, plus relative_error of the prediction
    relative_error: float = 0.15  # of the static prediction (flat-ground depth, billboard objects)
    growth_frames: int = 10  # box growth is fitted over this many frames on either side
    smooth_frames: int = 4  # per-box scores are median-smoothed over this many frames on either side
    threshold: float = 0.9  # score above which a box moves
    uncertain_band: float = 0.05  # a track whose median score is this close (log ratio) to the threshold ...
    min_evidence_frames: int = 3  # ... or that has fewer frames with evidence is uncertain


@dataclass(frozen=True)
class EgoMotion:
    """One frame's camera motion: rotation (rad/s, the camera's axes), focus of expansion (pixels), the background
    cells it was fitted to (centres, inverse times to contact, weights, edge normals)."""

    omega: NDArray[np.float64]
    foe: NDArray[np.float64]
    cell_xy: NDArray[np.float64]
    cell_rho: NDArray[np.float64]
    cell_weight: NDArray[np.float64]  # 1 - coherence: how fully a cell's events pin its flow down
    cell_normal: NDArray[np.float64]  # the dominant edge normal of each cell's sharp image


@dataclass(frozen=True)
class TrackMotion:
    """The decision on one track: what the report lists per track."""

    track_id: int
    cls: str
    decision: Decision
    score: float  # median score of the frames with evidence (moving above `threshold`)
    confidence: float  # 0-1: margin from the threshold and amount of evidence
    frames: int
    evidence_frames: int
    moving_frames: int
    why: str


@dataclass(frozen=True)
class MotionResult:
    """Per box (rows of the input table): score (NaN without evidence), smoothed score, moving flag; per track the
    decision; per frame the ego-motion; and the horizon row and speed-to-height ratios used."""

    table: np.ndarray  # the input table with `moving` decided
    score: NDArray[np.float64]
    smoothed: NDArray[np.float64]
    tracks: list[TrackMotion]
    ego: list[EgoMotion | None]
    horizon_y: float
    speed_per_height: NDArray[np.float64]  # k = T_z / camera height per frame (1/s), NaN where unknown
    flow: NDArray[np.float64] = field(repr=False)  # per box: measured event flow (2), NaN where none
    predicted: NDArray[np.float64] = field(repr=False)  # per box: static prediction of the centre's flow


# ---------------------------------------------------------------------------------------------------- kernels


@njit(fastmath=True)
def _sharpness(x: np.ndarray, y: np.ndarray, t: np.ndarray, ux: float, uy: float, x0: float, y0: float,
               scale: float, image: np.ndarray) -> float:  # pragma: no cover - compiled
    """Sum of squares of the bilinear vote of events warped by flow (ux, uy) to t = 0, on a grid of `scale` px."""
    h, w = image.shape
    image[:] = 0.0
    for i in range(x.shape[0]):
        gx = (x[i] - ux * t[i] - x0) / scale
        gy = (y[i] - uy * t[i] - y0) / scale
        ix = int(np.floor(gx))
        iy = int(np.floor(gy))
        if ix < 0 or iy < 0 or ix >= w - 1 or iy >= h - 1:
            continue
        fx = gx - ix
        fy = gy - iy
        image[iy, ix] += (1 - fx) * (1 - fy)
        image[iy, ix + 1] += fx * (1 - fy)
        image[iy + 1, ix] += (1 - fx) * fy
        image[iy + 1, ix + 1] += fx * fy
    total = 0.0
    for r in range(h):
        for c in range(w):
            total += image[r, c] * image[r, c]
    return total


@njit(fastmath=True)
def _best_flow(x: np.ndarray, y: np.ndarray, t: np.ndarray, x0: float, y0: float, width: float, height: float,
               centre_x: float, centre_y: float, half_range: float, span_s: float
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


# ------------------------------------------------------------------------------------------------- geometry


def rotational_basis(px: np.ndarray, py: np.ndarray, focal: float, cx: float, cy: float) -> np.ndarray:
    """(N, 2, 3): the image flow (px/s) at pixels (px, py) per unit rotation rate about the camera's axes."""
    xn, yn = (px - cx) / focal, (py - cy) / focal
    basis = np.empty((len(px), 2, 3))
    basis[:, 0] = np.stack([xn * yn, -(1 + xn**2), yn], axis=1)
    basis[:, 1] = np.stack([1 + yn**2, -xn * yn, -xn], axis=1)
    return basis * focal


def fit_ego_motion(cell_xy: np.ndarray, flow: np.ndarray, weight: np.ndarray, focal: float, cx: float, cy: float,
                   prior_foe: np.ndarray, iterations: int = 30) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(omega, foe, rho per cell) explaining the cells' flows as one rigid motion of a static world, by
    alternating least squares with Huber weights; a prior holds the foe near `prior_foe` when the ego barely
    translates (the foe is then undetermined)."""
    basis = rotational_basis(cell_xy[:, 0], cell_xy[:, 1], focal, cx, cy)
    omega, foe = np.zeros(3), prior_foe.astype(np.float64).copy()
    robust = np.ones(len(flow))
    rho = np.zeros(len(flow))
    for _ in range(iterations):
        derotated = flow - basis @ omega
        away = cell_xy - foe
        rho = np.clip(np.sum(derotated * away, axis=1) / np.maximum(np.sum(away**2, axis=1), 1.0), 0.0, None)
        # linear in (omega, foe): flow - rho p = B omega - rho foe
        design = np.concatenate([basis, -rho[:, None, None] * np.eye(2)[None]], axis=2).reshape(-1, 5)
        target = (flow - rho[:, None] * cell_xy).reshape(-1)
        w = np.repeat(weight * robust, 2)
        total = max(float(w.sum()), 1.0)
        ridge = np.array([1e-4 * focal**2] * 3 + [3e-2] * 2) * total  # rotation to 0, the foe to its prior
        lhs = design.T @ (design * w[:, None]) + np.diag(ridge)
        rhs = design.T @ (target * w) + ridge * np.r_[0.0, 0.0, 0.0, prior_foe]
        solution = np.linalg.solve(lhs, rhs)
        omega, foe = solution[:3], solution[3:]
        residual = np.linalg.norm(flow - basis @ omega - rho[:, None] * (cell_xy - foe), axis=1)
        scale = max(1.4826 * float(np.median(residual)), 5.0)
        robust = np.minimum(1.0, 1.5 * scale / np.maximum(residual, 1e-9))
    return omega, foe, rho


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


def _measure_frame(x: np.ndarray, y: np.ndarray, t: np.ndarray, stride: int, boxes: np.ndarray,
                   previous: EgoMotion | None,
                   prior_foe: np.ndarray, intrinsics: tuple[float, float, float], config: MotionConfig
                   ) -> _FrameMeasure:
    focal, cx, cy = intrinsics
    span = config.window_ms / 1e3
    # rectified events sit on whole pixels: undithered, the zero flow keeps every vote on one grid point and wins
    dither = np.random.default_rng(len(x)).uniform(-0.5, 0.5, (2, len(x)))
    xf, yf = x + dither[0], y + dither[1]
    covered = np.zeros((EVENT_HEIGHT, EVENT_WIDTH), bool)
    for x1, y1, x2, y2 in boxes:
        covered[max(int(y1) - 4, 0):int(y2) + 5, max(int(x1) - 4, 0):int(x2) + 5] = True
    background = ~covered[y, x]
    cell = config.cell_px
    cols = -(-EVENT_WIDTH // cell)
    cell_of = (y // cell).astype(np.int64) * cols + x // cell
    keys = np.where(background, cell_of, -1).astype(np.int16)  # few cells: a stable sort of int16 is a radix sort
    order = np.argsort(keys, kind="stable")
    ids = keys[order]
    starts = np.searchsorted(ids, np.arange(cols * -(-EVENT_HEIGHT // cell) + 1))
    centres, flows, weights, normals = [], [], [], []
    for c in range(len(starts) - 1):
        idx = _subsample(order[starts[c]:starts[c + 1]], config.max_cell_events)
        if not _enough((starts[c + 1] - starts[c]) * stride, float(cell * cell), config):
            continue
        centre = np.array([xf[idx].mean(), yf[idx].mean()])
        guess, half = np.zeros(2), config.max_flow_px_s
        if previous is not None:
            guess = (rotational_basis(centre[:1], centre[1:], focal, cx, cy)[0] @ previous.omega
                     + _nearest_rho(previous, centre) * (centre - previous.foe))
            half = 300.0
        x0, y0 = float(c % cols * cell), float(c // cols * cell)
        ux, uy, coherence, nx, ny = _best_flow(xf[idx], yf[idx], t[idx], x0, y0, float(cell), float(cell),
                                               float(guess[0]), float(guess[1]), half, span)
        centres.append(centre)
        flows.append((ux, uy))
        weights.append(1.0 - coherence)  # an edge's cell pins down its normal flow only
        normals.append((nx, ny))
    ego = None
    if len(centres) >= 4:
        xy = np.array(centres)
        omega, foe, rho = fit_ego_motion(xy, np.array(flows), np.array(weights), focal, cx, cy, prior_foe)
        ego = EgoMotion(omega, foe, xy, rho, np.array(weights), np.array(normals))
    box_flow = np.full((len(boxes), 2), np.nan)
    box_normal = np.full((len(boxes), 3), np.nan)  # coherence, nx, ny
    for i, (x1, y1, x2, y2) in enumerate(boxes):
        dx, dy = 0.15 * (x2 - x1), 0.15 * (y2 - y1)
        inside = np.flatnonzero((xf >= x1 + dx) & (xf < x2 - dx) & (yf >= y1 + dy) & (yf < y2 - dy))
        idx = _subsample(inside, config.max_box_events)
        if _enough(len(inside) * stride, float((x2 - x1 - 2 * dx) * (y2 - y1 - 2 * dy)), config):
            ux, uy, coherence, nx, ny = _best_flow(xf[idx], yf[idx], t[idx], float(x1), float(y1),
                                                   float(x2 - x1), float(y2 - y1), 0.0, 0.0, config.max_flow_px_s, span)
            box_flow[i] = ux, uy
            box_normal[i] = coherence, nx, ny
    return _FrameMeasure(ego, box_flow, box_normal)


def _nearest_rho(ego: EgoMotion, point: np.ndarray) -> float:
    return float(ego.cell_rho[np.argmin(np.sum((ego.cell_xy - point) ** 2, axis=1))])


@dataclass(frozen=True)
class MotionMeasurement:
    """What the events say, before any threshold: per box its event flow (NaN where too few events), how much of
    it is an edge's normal flow, per frame the ego-motion (None where the world is still or unseen), the intrinsics and frame times."""

    flow: np.ndarray
    normal: np.ndarray  # per box: coherence and edge normal of its flow (NaN where no flow)
    ego: list[EgoMotion | None]
    intrinsics: tuple[float, float, float]
    timestamps_us: np.ndarray


def measure_motion(seq: Sequence, table: np.ndarray, config: MotionConfig, progress: bool = False
                   ) -> MotionMeasurement:
    """One pass over the events of the frames that hold boxes: ego-motion and the boxes' event flows."""
    timing = seq.frame_timing
    fx, fy, cx, cy = seq.calibration.event_rect.camera_matrix
    intrinsics = (0.5 * (fx + fy), cx, cy)
    rectifier = EventRectifier.create(seq.rectify_map, "rectified")
    boxes = table_corners(table)
    frame = table["frame"].astype(np.int64)
    bad = (frame < 0) | (frame >= timing.n_frames)
    if bad.any():
        raise DsecmodError(f"{int(bad.sum())} boxes name frames outside the sequence's {timing.n_frames}", seq.path,
                           "give the labels of this sequence")
    flow = np.full((len(table), 2), np.nan)
    normal = np.full((len(table), 3), np.nan)
    ego: list[EgoMotion | None] = [None] * timing.n_frames
    wanted = np.unique(frame)
    half_us = int(round(config.window_ms * 500))
    prior_foe = np.array([cx, cy])  # driving ahead: the foe near the principal point
    previous: EgoMotion | None = None
    with seq.events() as stream:
        for f in tqdm(wanted, desc=f"motion {seq.path.name}", unit="frame", disable=not progress, mininterval=0.5):
            t_f = int(timing.timestamps_us[f])
            window = stream.window(t_f - half_us, t_f + half_us)
            stride = max(1, -(-len(window) // config.max_window_events))  # bounded memory in the busiest window
            events, _ = rectifier.rectify(Events(window.x[::stride], window.y[::stride], window.p[::stride],
                                                 window.t[::stride]))
            flat = events.y.astype(np.int32) * EVENT_WIDTH + events.x
            hot = np.bincount(flat, minlength=EVENT_WIDTH * EVENT_HEIGHT)[flat] * stride > config.hot_pixel_events
            x, y = events.x[~hot].astype(np.int32), events.y[~hot].astype(np.int32)
            t = (events.t[~hot] - t_f) / 1e6
            rows = np.flatnonzero(frame == f)
            measure = _measure_frame(x, y, t, stride, boxes[rows], previous, prior_foe, intrinsics, config)
            flow[rows], normal[rows] = measure.box_flow, measure.box_normal
            ego[f] = previous = measure.ego
    return MotionMeasurement(flow, normal, ego, intrinsics, timing.timestamps_us.copy())


def estimate_motion(seq: Sequence, table: np.ndarray, config: MotionConfig | None = None,
                    progress: bool = False) -> MotionResult:
    """Decide per box and per track of `table` (canonical labels of `seq`, rectified event frame) whether it moves."""
    config = config or MotionConfig()
    return decide_motion(measure_motion(seq, table, config, progress), table, config)


def decide_motion(measurement: MotionMeasurement, table: np.ndarray, config: MotionConfig) -> MotionResult:
    """The decisions from what `measure_motion` measured (cheap: thresholds can be tried without the events)."""
    focal, cx, cy = measurement.intrinsics
    horizon = cy  # a level camera (DSEC's mount): the horizon of flat ground is the principal row
    frame = table["frame"].astype(np.int64)
    ego = measurement.ego
    k = _speed_per_height(ego, horizon, focal, np.unique(frame), len(ego))
    return _decide(table, table_corners(table), frame, measurement.flow, measurement.normal, ego, horizon, k,
                   measurement.intrinsics, measurement.timestamps_us, config)


def _speed_per_height(ego: list[EgoMotion | None], horizon: float, focal: float, wanted: np.ndarray,
                      n_frames: int) -> np.ndarray:
    """k = T_z / camera height per frame, from `rho f / (y - horizon)` of the cells below the horizon (the road
    under a cell is its farthest point, so the ground's cells give k): the median over the cells of +-5 frames
    (speed changes slowly) of those ratios, leaving out cells whose flow failed (far below the others); 0 where the
    world is still; interpolated where unknown."""
    ratios: dict[int, np.ndarray] = {}
    k = np.full(n_frames, np.nan)
    for f in wanted:
        e = ego[f]
        if e is None:
            continue
        below = e.cell_xy[:, 1] - horizon
        radial = e.cell_xy - e.foe
        radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-9)
        # an edge shows only its normal flow: it says how far a cell expands as much as its normal points away
        # from the foe (a lane marking or curb pointing at the foe says nothing)
        seen = e.cell_weight + (1 - e.cell_weight) * np.sum(e.cell_normal * radial, axis=1) ** 2
        ground = (below > 40) & (seen >= 0.6)
        ratios[int(f)] = e.cell_rho[ground] * focal / below[ground]
    for j, f in enumerate(wanted):
        if ego[f] is None:
            k[f] = 0.0
            continue
        near = [ratios[int(g)] for g in wanted[max(j - 5, 0):j + 6] if int(g) in ratios]
        pooled = np.concatenate(near) if near else np.zeros(0)
        if len(pooled) >= 5:
            pooled = pooled[pooled > 0.3 * np.median(pooled[pooled > 0]) if (pooled > 0).any() else pooled > 0]
            if len(pooled):
                k[f] = _mode(pooled)
    known = np.flatnonzero(np.isfinite(k))
    if len(known):
        k = np.interp(np.arange(n_frames), known, k[known])
    return k


def _mode(ratios: np.ndarray) -> float:
    """The most frequent value of positive ratios (the peak of a smoothed histogram of their logarithms): the road's
    cells agree on k, while failed cells scatter below it and cells of things closer than the road above it."""
    logs = np.log(ratios[ratios > 0])
    if len(logs) < 3:
        return float(np.median(ratios))
    bins = np.arange(logs.min() - 0.3, logs.max() + 0.35, 0.05)
    counts, _ = np.histogram(logs, bins)
    smooth = np.convolve(counts, np.exp(-0.5 * (np.arange(-6, 7) / 3.0) ** 2), mode="same")  # sigma 0.15 in log
    return float(np.exp(bins[int(np.argmax(smooth))] + 0.025))


def _box_growth(table: np.ndarray, boxes: np.ndarray, times_s: np.ndarray, config: MotionConfig
                ) -> tuple[np.ndarray, np.ndarray]:
    """Per box (`times_s` per box): the growth rate d log(size)/dt of its track's boxes (least squares over +-growth_frames, boxes
    clear of the image border only) and the time span it was fitted over; NaN where fewer than 3 boxes."""
    size = np.sqrt(np.clip(boxes[:, 2] - boxes[:, 0], 1e-3, None) * np.clip(boxes[:, 3] - boxes[:, 1], 1e-3, None))
    clear = ((boxes[:, 0] > 2) & (boxes[:, 1] > 2) & (boxes[:, 2] < EVENT_WIDTH - 2)
             & (boxes[:, 3] < EVENT_HEIGHT - 2))
    growth, span = np.full(len(table), np.nan), np.zeros(len(table))
    frame, track = table["frame"].astype(np.int64), table["track_id"].astype(np.int64)
    for tid in np.unique(track):
        rows = np.flatnonzero(track == tid)
        rows = rows[np.argsort(frame[rows], kind="stable")]
        for j, r in enumerate(rows):
            near = rows[max(j - config.growth_frames, 0):j + config.growth_frames + 1]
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


def _decide(table: np.ndarray, boxes: np.ndarray, frame: np.ndarray, flow: np.ndarray, normal: np.ndarray,
            ego: list[EgoMotion | None],
            horizon: float, k: np.ndarray, intrinsics: tuple[float, float, float], timestamps_us: np.ndarray,
            config: MotionConfig) -> MotionResult:
    focal, cx, cy = intrinsics
    n = len(table)
    centre = np.stack([(boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2], axis=1)
    omega = np.array([e.omega if e is not None else np.zeros(3) for e in ego])[frame] if n else np.zeros((0, 3))
    foe = np.array([e.foe if e is not None else (cx, horizon) for e in ego])[frame] if n else np.zeros((0, 2))
    rho = k[frame] * np.clip(boxes[:, 3] - horizon, 0.0, None) / focal  # inverse time to contact if static
    rotation = np.einsum("nij,nj->ni", rotational_basis(centre[:, 0], centre[:, 1], focal, cx, cy), omega)
    translation = rho[:, None] * (centre - foe)
    predicted = rotation + translation
    size = np.sqrt(np.clip((boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1]), 1.0, None))
    # an error of depth or of k scales the translational flow: it moves the prediction along the radial direction
    # (away from the foe) only, so the relative error widens that component, not the one across it
    radial = centre - foe
    radial /= np.maximum(np.linalg.norm(radial, axis=1, keepdims=True), 1e-9)
    residual = _aperture_residual_vector(flow - predicted, normal)
    along = np.sum(residual * radial, axis=1)
    across = residual[:, 0] * -radial[:, 1] + residual[:, 1] * radial[:, 0]
    floor = config.flow_floor_px_s + config.flow_size_px2_s / size
    z_flow = np.hypot(along / (floor + config.relative_error * np.linalg.norm(translation, axis=1)), across / floor)
    growth, span = _box_growth(table, boxes, timestamps_us[frame] / 1e6, config)
    growth_error = (config.growth_floor_s + config.label_noise_px / (size * np.maximum(span, 1e-3))
                    + config.relative_error * rho)
    z_growth = np.abs(growth - rho) / growth_error
    both = np.isfinite(z_flow) & np.isfinite(z_growth)
    score = np.where(both, np.sqrt((np.nan_to_num(z_flow) ** 2 + np.nan_to_num(z_growth) ** 2) / 2),
                     np.where(np.isfinite(z_flow), z_flow, z_growth))
    smoothed = np.full(n, np.nan)
    out = table.copy()
    tracks: list[TrackMotion] = []
    for tid in np.unique(table["track_id"]):
        rows = np.flatnonzero(table["track_id"] == tid)
        rows = rows[np.argsort(frame[rows], kind="stable")]
        s = score[rows]
        for j, r in enumerate(rows):
            near = s[max(j - config.smooth_frames, 0):j + config.smooth_frames + 1]
            if np.isfinite(near).any():
                smoothed[r] = float(np.nanmedian(near))
        track = _track_decision(int(tid), str(table["class"][rows[0]]), s, smoothed[rows], rows, flow, predicted,
                                growth, rho, config)
        tracks.append(track)
        fallback = {"moving": 1, "static": 0}.get(track.decision)
        known = np.isfinite(smoothed[rows])
        flags = np.where(known, smoothed[rows] > config.threshold, 0).astype(np.uint8)
        unknown = table["moving"][rows] if fallback is None else fallback  # uncertain: the input's flag stands
        flags = np.where(known, flags, unknown)
        out["moving"][rows] = flags
    return MotionResult(out, score, smoothed, tracks, ego, horizon, k, flow, predicted)


def _track_decision(tid: int, cls: str, score: np.ndarray, smoothed: np.ndarray, rows: np.ndarray,
                    flow: np.ndarray, predicted: np.ndarray, growth: np.ndarray, rho: np.ndarray,
                    config: MotionConfig) -> TrackMotion:
    evidence = np.isfinite(score)
    n_evidence = int(evidence.sum())
    moving_frames = int(np.sum(np.nan_to_num(smoothed, nan=-1.0) > config.threshold))
    if n_evidence == 0:
        return TrackMotion(tid, cls, "uncertain", float("nan"), 0.0, len(rows), 0, moving_frames,
                           "no frame with enough events or box growth to measure")
    median = float(np.median(score[evidence]))
    margin = abs(np.log(max(median, 1e-6) / config.threshold))
    if n_evidence < config.min_evidence_frames or margin < config.uncertain_band:
        decision = "uncertain"
    else:
        decision = "moving" if median > config.threshold else "static"
    confidence = float(np.clip(margin / np.log(3.0), 0.0, 1.0) * min(1.0, n_evidence / 10))
    measured = rows[evidence & np.isfinite(flow[rows, 0])]
    grown = rows[evidence & np.isfinite(growth[rows])]
    parts = []
    if len(measured):
        parts.append(f"event flow {np.median(np.linalg.norm(flow[measured], axis=1)):.0f} px/s vs "
                     f"{np.median(np.linalg.norm(predicted[measured], axis=1)):.0f} if static "
                     f"(off by {np.median(np.linalg.norm(flow[measured] - predicted[measured], axis=1)):.0f})")
    if len(grown):
        parts.append(f"box growth {np.median(growth[grown]):+.2f}/s vs {np.median(rho[grown]):+.2f} if static")
    why = "; ".join(parts) + f"; {n_evidence} of {len(rows)} frames"
    return TrackMotion(tid, cls, decision, median, confidence, len(rows), n_evidence, moving_frames, why)
