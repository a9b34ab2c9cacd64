"""`dsecmod synth`: a synthetic DSEC sequence in the exact on-disk format, with its ground-truth labels.

The street of `world.py` is rendered through the calibrated cameras: the event camera (camRect0, then distorted
into the raw sensor through the rectify map that is written beside the events) drives the pixel model of
`dvs.py` at `sim_rate_hz`; the RGB camera (camRect1, 1440x1080) is exposed with auto-exposure, motion blur over
the exposure and sensor noise. Labels are the road users' boxes in the rectified event frame at each image time.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Never, cast

import cv2
import numpy as np
import yaml
from tqdm import tqdm

from dsecmod import __version__
from dsecmod.dsec.calibration import Calibration, write_calibration
from dsecmod.dsec.events import EventWriter
from dsecmod.dsec.frames import write_exposure_timestamps, write_timestamps
from dsecmod.dsec.images import write_dsec_png
from dsecmod.dsec.rectify import RectifyMap
from dsecmod.errors import DsecmodError
from dsecmod.events.record import Events
from dsecmod.files import output_folder
from dsecmod.labels.canonical import LabelsMeta, empty_labels, write_labels
from dsecmod.synth.calibration import synthetic_calibration
from dsecmod.synth.dvs import PixelState, assemble_step, dvs_step
from dsecmod.synth.linalg import matmul
from dsecmod.synth.render import StreetRenderer, View
from dsecmod.synth.sensor import GAMMA_LUT, expose
from dsecmod.synth.textures import Texture, facade_texture, ground_texture, road_user_texture, sky_texture
from dsecmod.synth.world import (
    MANOEUVRES,
    MOVING_MIN_SPEED_M_S,
    EgoTrajectory,
    RoadUser,
    auto_manoeuvres,
    plan_road_users,
)

FRAME_START_US = 60_000  # first image 60 ms after the first event: its frame-interval window is covered
AE_TARGET = 0.45  # auto-exposure aims at exposure_ms * mean radiance = AE_TARGET
SIGNAL_PER_MS = 1 / 0.9  # normalised sensor signal per unit radiance per ms (mean signal 0.5 on target)
FULL_WELL_E = 4000.0
READ_NOISE_E = 8.0
# one label: frame, t (us), track id, class, x1, y1, x2, y2 (event pixels), moving (0/1)
LabelRow = tuple[int, int, int, str, float, float, float, float, int]
MIN_VISIBLE_PX = 12
MIN_VISIBLE_FRACTION = 0.15
MARKER = "synth.yaml"  # the config a sequence was made with: what marks a folder as synth's own


@dataclass(frozen=True)
class Illumination:
    """Light level and what follows from it: ambient radiance, ego speed, exposure limits, sensor noise."""

    ambient: float
    speed_range_m_s: tuple[float, float]
    background_rate_hz: float  # background-activity noise events per pixel per second
    max_exposure_ms: float = 15.0
    max_gain: float = 4.0


ILLUMINATIONS = {
    "day": Illumination(ambient=1.0, speed_range_m_s=(6.0, 12.0), background_rate_hz=0.05),
    "twilight": Illumination(ambient=0.12, speed_range_m_s=(5.0, 11.0), background_rate_hz=0.2),
    "night": Illumination(ambient=0.004, speed_range_m_s=(5.0, 10.0), background_rate_hz=0.6, max_gain=2.0),
}


@dataclass(frozen=True)
class SynthConfig:
    """Everything that determines a synthetic sequence; the same config and seed give the same files."""

    seconds: float = 10.0
    seed: int = 0
    illumination: str = "day"
    sim_rate_hz: float = 500.0  # event-camera samples per second (log intensity linear in between)
    frame_rate_hz: float = 20.0
    contrast_threshold: float = 0.15
    threshold_spread: float = 0.03
    refractory_us: float = 60.0
    log_epsilon: float = 0.003  # dark signal added before the log: low light loses contrast
    hot_pixel_fraction: float = 3e-5
    hot_pixel_rate_hz: tuple[float, float] = (1_000.0, 30_000.0)  # log-uniform per hot pixel, as in real Gen3
    ego: str = "auto"  # the drive: straight, stop, curve, stop+curve, or auto (by seed, see auto_manoeuvres)

    def __post_init__(self) -> None:
        if self.illumination not in ILLUMINATIONS:
            raise DsecmodError(f"unknown illumination '{self.illumination}'", fix="use day, twilight or night")
        if not 0.2 <= self.seconds <= 3600:
            raise DsecmodError(f"seconds must be between 0.2 and 3600, got {self.seconds}", fix="pass --seconds S")
        if self.ego != "auto" and self.ego not in MANOEUVRES:
            raise DsecmodError(f"unknown ego drive '{self.ego}'", fix=f"use auto, {', '.join(MANOEUVRES)}")

    @property
    def manoeuvres(self) -> str:
        """The ego's drive this config gives: `ego`, or for auto what the seed picks (where it fits)."""
        return auto_manoeuvres(self.seed, self.seconds) if self.ego == "auto" else self.ego


@dataclass(frozen=True)
class SynthResult:
    """What `synthesize` wrote: the sequence folder and its numbers of events, frames, boxes and tracks."""

    path: Path
    n_events: int
    n_frames: int
    n_boxes: int
    n_tracks: int


def synthesize(
    out_root: str | Path,
    name: str,
    config: SynthConfig,
    calibration: Calibration | None = None,
    overwrite: bool = False,
    progress: bool = True,
) -> SynthResult:
    """Write `out_root/name/` in the DSEC layout plus labels.csv/labels.yaml; atomic: the sequence appears only
    when complete (it is built in `out_root/.name.partial/`)."""
    out_root = output_folder(out_root)
    final = out_root / name
    if final.exists() and not overwrite:
        raise DsecmodError("sequence folder already exists", final, "choose another --name or pass --overwrite")
    if final.exists() and not (final / MARKER).is_file():  # --overwrite replaces only what synth wrote
        raise DsecmodError(
            f"not a synthetic sequence (no {MARKER}); --overwrite replaces only those",
            final,
            "choose another --name, or move the folder away",
        )
    partial = out_root / f".{name}.partial"
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    try:
        result = _generate(partial, name, config, calibration or synthetic_calibration(), progress)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    if final.exists():
        shutil.rmtree(final)
    os.replace(partial, final)
    return replace(result, path=final)


def plan_street(
    rng: np.random.Generator, config: SynthConfig, coarseness: float = 1.0
) -> tuple[EgoTrajectory, Texture, tuple[Texture, Texture], Texture, list[tuple[RoadUser, Texture]]]:
    """The street of a sequence before any rendering: ego drive, road users and every texture, drawn from `rng`
    in a fixed order. `coarseness` multiplies every texel size: the generator uses 1, the seed sweep of the tests a
    coarse one (cheap, and it makes the street's-end edge cases more frequent)."""
    light = ILLUMINATIONS[config.illumination]
    night = config.illumination != "day"
    ego = EgoTrajectory(rng, config.seconds, light.speed_range_m_s, config.manoeuvres)
    users = plan_road_users(rng, config.seconds, ego)
    length = ego.max_z + 250.0
    texel = 0.05 * coarseness
    ground = ground_texture(rng, length, 12.0, texel, night)
    facades = (facade_texture(rng, length, 22.0, texel, night), facade_texture(rng, length, 22.0, texel, night))
    sky = sky_texture(rng, 6000.0, 1600.0, 2.0 * coarseness, horizon_m=200.0)
    user_textures = [
        (u, road_user_texture(rng, u.cls, u.width_m, u.height_m, u.facing, night, 0.04 * coarseness)) for u in users
    ]
    return ego, ground, facades, sky, user_textures


def clock_offset_us(seed: int) -> int:
    """The absolute time (us) of a synthetic sequence's simulated time 0: events' t_offset, labels' t_us base."""
    return 50_000_000_000 + 1_000_000 * (seed % 100_000)


def _generate(folder: Path, name: str, config: SynthConfig, calib: Calibration, progress: bool) -> SynthResult:
    light = ILLUMINATIONS[config.illumination]
    rng = np.random.default_rng(config.seed)
    t_offset = clock_offset_us(config.seed)
    ego, ground, facades, sky, user_textures = plan_street(rng, config)
    gray = StreetRenderer("gray", light.ambient, ground, facades, sky, user_textures, ego)
    rgb = StreetRenderer("rgb", light.ambient, ground, facades, sky, user_textures, ego)

    rectify = RectifyMap.from_calibration(calib)
    rectify.write(folder / "events/left/rectify_map.h5")
    (folder / "calibration").mkdir()
    write_calibration(calib, folder / "calibration/cam_to_cam.yaml")
    cameras = _Cameras(calib, rectify)

    n_steps = int(round(config.seconds * config.sim_rate_hz))
    timing = _frame_timing(rng, config, light, cameras, rgb, ego)
    bar = tqdm(total=n_steps + len(timing[0]), desc=f"synth {name}", unit="step", disable=not progress, mininterval=0.5)
    n_events = _simulate_events(
        folder / "events/left/events.h5", config, light, rng, gray, cameras, ego, t_offset, n_steps, bar
    )
    table = _render_frames(folder, config, light, rng, rgb, gray, cameras, ego, t_offset, timing, bar)
    bar.close()

    ts, start, end = (a + t_offset for a in timing[:3])
    write_timestamps(folder / "images/timestamps.txt", ts)
    write_exposure_timestamps(folder / "images/left/exposure_timestamps.txt", start, end)
    source = f"dsecmod {__version__} synth seed={config.seed} illumination={config.illumination}"
    write_labels(folder, table, LabelsMeta(sequence=name, source=source, n_frames=len(ts)))
    (folder / MARKER).write_text(yaml.safe_dump({"dsecmod": __version__, **asdict(config)}, sort_keys=False))
    return SynthResult(folder, n_events, len(ts), len(table), len(np.unique(table["track_id"])))


class _Cameras:
    """The event camera (rectified with a margin for distortion, and plain for labels) and the RGB camera."""

    def __init__(self, calib: Calibration, rectify: RectifyMap) -> None:
        rect0, rect1 = calib.cameras["camRect0"], calib.cameras["camRect1"]
        xy = rectify.xy
        margin = int(np.ceil(max(0.0, -xy.min(), xy[..., 0].max() - rect0.width, xy[..., 1].max() - rect0.height))) + 2
        self.margin = margin
        self.K_event = rect0.K
        self.K_margin = rect0.K.copy()
        self.K_margin[0, 2] += margin
        self.K_margin[1, 2] += margin
        self.event_size = (rect0.width, rect0.height)
        self.margin_size = (rect0.width + 2 * margin, rect0.height + 2 * margin)
        self.map_x = np.ascontiguousarray(xy[..., 0] + margin)
        self.map_y = np.ascontiguousarray(xy[..., 1] + margin)
        self.K_rgb = rect1.K
        self.rgb_size = (rect1.width, rect1.height)
        # camRect0 -> camRect1: X_r1 = R_rect1 (R_10 R_rect0^T X_r0 + t_10)
        self.R_10 = matmul(matmul(calib.R_rect1, calib.R_10), calib.R_rect0.T)
        self.t_10 = matmul(calib.R_rect1, calib.T_10[:3, 3])

    def event_view(self, ego: EgoTrajectory, t_s: float, with_margin: bool) -> View:
        R, t = ego.pose(t_s)
        K, (w, h) = (self.K_margin, self.margin_size) if with_margin else (self.K_event, self.event_size)
        return View(K, w, h, R, t)

    def rgb_view(self, ego: EgoTrajectory, t_s: float) -> View:
        R, t = ego.pose(t_s)
        return View(self.K_rgb, *self.rgb_size, matmul(self.R_10, R), matmul(self.R_10, t) + self.t_10)

    def sensor_image(self, rectified_with_margin: np.ndarray) -> np.ndarray:
        """What the raw (distorted) sensor sees: pixel (x, y) looks where rectify_map[y, x] points."""
        return cv2.remap(
            rectified_with_margin, self.map_x, self.map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )


def _log_intensity(image: np.ndarray, epsilon: float) -> np.ndarray:
    return cast(np.ndarray, cv2.log(image + np.float32(epsilon))).ravel()


def _simulate_events(
    path: Path,
    config: SynthConfig,
    light: Illumination,
    rng: np.random.Generator,
    gray: StreetRenderer,
    cameras: _Cameras,
    ego: EgoTrajectory,
    t_offset: int,
    n_steps: int,
    bar: tqdm[Never],
) -> int:
    """Run the pixel model over the whole sequence and stream its events, with noise, into events.h5."""
    width, height = cameras.event_size
    n_pixels = width * height

    def sample(t_s: float) -> np.ndarray:
        return _log_intensity(
            cameras.sensor_image(gray.render(cameras.event_view(ego, t_s, True), t_s)), config.log_epsilon
        )

    log_prev = sample(0.0)
    state = PixelState.create(log_prev, config.contrast_threshold, config.threshold_spread, rng)
    n_hot = max(1, int(round(config.hot_pixel_fraction * n_pixels)))
    hot = rng.choice(n_pixels, n_hot, replace=False)
    hot_polarity = rng.integers(0, 2, n_hot).astype(np.uint8)
    log_rate = np.log(config.hot_pixel_rate_hz)
    hot_rate = np.exp(rng.uniform(float(log_rate[0]), float(log_rate[1]), n_hot))
    capacity = 4 * n_pixels  # room for every pixel to cross four thresholds in one step, plus noise
    out_pixel = np.empty(capacity, np.int64)
    out_t = np.empty(capacity, np.float64)
    out_p = np.empty(capacity, np.uint8)
    dt_us = 1e6 / config.sim_rate_hz
    with EventWriter(path, t_offset) as writer:
        for k in range(1, n_steps + 1):
            t0, t1 = (k - 1) * dt_us, k * dt_us
            log_cur = sample(t1 / 1e6)
            n = dvs_step(
                log_prev,
                log_cur,
                t0,
                t1,
                state.reference,
                state.last_event_us,
                state.threshold_on,
                state.threshold_off,
                config.refractory_us,
                out_pixel,
                out_t,
                out_p,
            )
            if n < 0:
                raise RuntimeError("event buffer overflow in the pixel model")
            n_ba = rng.poisson(light.background_rate_hz * n_pixels * dt_us * 1e-6)
            hot_idx = np.repeat(np.arange(n_hot), rng.poisson(hot_rate * dt_us * 1e-6))
            m = n + n_ba + len(hot_idx)
            if m > capacity:
                raise RuntimeError("event buffer overflow in the pixel model")
            out_pixel[n : n + n_ba] = rng.integers(0, n_pixels, n_ba)
            out_pixel[n + n_ba : m] = hot[hot_idx]
            out_t[n:m] = rng.uniform(t0, t1, m - n)
            out_p[n : n + n_ba] = rng.integers(0, 2, n_ba)
            out_p[n + n_ba : m] = hot_polarity[hot_idx]
            x, y, p, t = assemble_step(out_pixel, out_t, out_p, m, t0, width)
            t += t_offset
            writer.append(Events(x=x, y=y, p=p, t=t))
            log_prev = log_cur
            bar.update()
    return writer.n_written


def _frame_timing(
    rng: np.random.Generator,
    config: SynthConfig,
    light: Illumination,
    cameras: _Cameras,
    rgb: StreetRenderer,
    ego: EgoTrajectory,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Relative image timestamps, exposure start/end (us) and gain per frame, from a lagging auto-exposure that
    meters the scene's mean radiance at each frame (a cheap low-resolution render)."""
    period = 1e6 / config.frame_rate_hz
    end_us = config.seconds * 1e6
    n = int((end_us - FRAME_START_US - light.max_exposure_ms * 1000) // period) + 1
    mid = FRAME_START_US + np.arange(n) * period + rng.normal(0, 3.0, n)
    exposure_ms = np.empty(n)
    gain = np.empty(n)
    desired = AE_TARGET / max(_mean_radiance(rgb, cameras, ego, 0.0), 1e-6)
    for i in range(n):
        exposure_ms[i] = float(np.clip(desired, 0.5, light.max_exposure_ms))
        gain[i] = float(np.clip(desired / exposure_ms[i], 1.0, light.max_gain))
        desired = 0.7 * desired + 0.3 * AE_TARGET / max(_mean_radiance(rgb, cameras, ego, mid[i] / 1e6), 1e-6)
    mid = np.round(mid).astype(np.int64)
    half = np.round(exposure_ms * 500).astype(np.int64)
    skew = rng.integers(-4, 5, n)  # left mid-exposure differs by a few us from the stereo mean (timestamps.txt)
    start = mid + skew - half
    return mid, start, start + 2 * half, gain


def _mean_radiance(rgb: StreetRenderer, cameras: _Cameras, ego: EgoTrajectory, t_s: float) -> float:
    view = cameras.rgb_view(ego, t_s)
    small = View(matmul(np.diag([0.125, 0.125, 1.0]), view.K), view.width // 8, view.height // 8, view.R, view.t)
    return float(rgb.render(small, t_s).mean())


def _render_frames(
    folder: Path,
    config: SynthConfig,
    light: Illumination,
    rng: np.random.Generator,
    rgb: StreetRenderer,
    gray: StreetRenderer,
    cameras: _Cameras,
    ego: EgoTrajectory,
    t_offset: int,
    timing: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    bar: tqdm[Never],
) -> np.ndarray:
    """Expose, blur and write every RGB frame; collect the labels at each image time."""
    mid, start, end, gain = timing
    image_dir = folder / "images/left/rectified"
    image_dir.mkdir(parents=True)
    w, h = cameras.rgb_size
    pad = 32
    pool = np.empty((h + pad, w + pad, 3), np.float32)
    cv2.setRNGSeed(int(config.seed))
    cv2.randn(pool, 0.0, 1.0)  # type: ignore[call-overload]  # OpenCV's stubs lack its scalar mean/stddev
    ids = np.zeros(cameras.event_size[::-1], np.int32)
    rows: list[LabelRow] = []
    for i in range(len(mid)):
        exposure_ms = (end[i] - start[i]) / 1000.0
        radiance = _exposed_radiance(rgb, cameras, ego, int(start[i]), int(end[i]))
        oy, ox, ry, rx = rng.integers(0, pad, 4)
        image = expose(
            radiance,
            exposure_ms * SIGNAL_PER_MS,
            FULL_WELL_E,
            READ_NOISE_E,
            float(gain[i]),
            pool[oy : oy + h, ox : ox + w],
            pool[ry : ry + h, rx : rx + w],
            GAMMA_LUT,
        )
        write_dsec_png(image_dir / f"{i:06d}.png", image)
        rows += _frame_labels(gray, cameras, ego, i, int(mid[i]), t_offset, ids)
        bar.update()
    table = empty_labels(len(rows))
    for j, row in enumerate(rows):
        table[j] = row
    return table


def _exposed_radiance(
    rgb: StreetRenderer, cameras: _Cameras, ego: EgoTrajectory, start_us: int, end_us: int
) -> np.ndarray:
    """Mean radiance over the exposure: one full-resolution render for short exposures; for long ones (night)
    up to 4 renders spread over the exposure, each at half resolution (motion blur is a low-pass anyway)."""
    exposure_ms = (end_us - start_us) / 1000.0
    n_sub = int(np.clip(np.ceil(exposure_ms / 4.0), 1, 4))
    times = [(start_us + (k + 0.5) * (end_us - start_us) / n_sub) / 1e6 for k in range(n_sub)]
    if n_sub == 1:
        return rgb.render(cameras.rgb_view(ego, times[0]), times[0])
    w, h = cameras.rgb_size
    half = np.zeros((h // 2, w // 2, 3), np.float32)
    for t_s in times:
        view = cameras.rgb_view(ego, t_s)
        # pixel centres: x_half = (x + 0.5) / 2 - 0.5
        scale = np.array([[0.5, 0, -0.25], [0, 0.5, -0.25], [0, 0, 1.0]])
        half += rgb.render(View(matmul(scale, view.K), w // 2, h // 2, view.R, view.t), t_s)
    half *= np.float32(1.0 / n_sub)
    return cv2.resize(half, (w, h), interpolation=cv2.INTER_LINEAR)


def _frame_labels(
    gray: StreetRenderer, cameras: _Cameras, ego: EgoTrajectory, frame: int, mid_us: int, t_offset: int, ids: np.ndarray
) -> list[LabelRow]:
    """Boxes of the road users visible in the rectified event frame at the image time (occlusion-aware)."""
    t_s = mid_us / 1e6
    view = cameras.event_view(ego, t_s, with_margin=False)
    footprint: dict[int, int] = {}
    gray.render(view, t_s, ids=ids, footprint=footprint)
    visible = np.bincount(ids.ravel(), minlength=max(footprint, default=0) + 1)
    rows = []
    for board, pix, _ in gray.visible_users(view, t_s):
        user = board.user
        seen = int(visible[user.track_id]) if user.track_id < len(visible) else 0
        total = footprint.get(user.track_id, 0)
        if seen < MIN_VISIBLE_PX or total == 0 or seen / total < MIN_VISIBLE_FRACTION:
            continue
        x1, y1 = np.clip(pix.min(axis=0), 0, [view.width, view.height])
        x2, y2 = np.clip(pix.max(axis=0), 0, [view.width, view.height])
        if x2 - x1 < 2 or y2 - y1 < 3:
            continue
        moving = int(user.speed(t_s, ego) >= MOVING_MIN_SPEED_M_S)
        rows.append((frame, mid_us + t_offset, user.track_id, user.cls, x1, y1, x2, y2, moving))
    return rows
