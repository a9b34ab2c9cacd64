"""One DSEC sequence folder, in the unzipped layout or with the per-sequence download names.

`Sequence(path)` finds the files, opens them lazily and says what is wrong with them (`problems()`), all without
reading the events: `summary()` costs a few hundred small reads on any size of file.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from dsecmod.dsec.calibration import Calibration, read_calibration
from dsecmod.dsec.download_record import download_problem, download_state
from dsecmod.dsec.events import EventStream
from dsecmod.dsec.frames import FrameTiming, read_frame_timing
from dsecmod.dsec.images import png_dimensions, read_rgb
from dsecmod.dsec.rectify import RectifyMap
from dsecmod.errors import DsecmodError
from dsecmod.protocol import LABELS_CSV

EVENT_WIDTH, EVENT_HEIGHT = 640, 480
RGB_WIDTH, RGB_HEIGHT = 1440, 1080

# Candidate locations, first found wins; "{name}" is the sequence name (per-sequence download file names).
CANDIDATES: dict[str, tuple[str, ...]] = {
    "events": ("events/left/events.h5", "events_left/events.h5", "{name}_events_left/events.h5", "events.h5"),
    "rectify_map": (
        "events/left/rectify_map.h5",
        "events_left/rectify_map.h5",
        "{name}_events_left/rectify_map.h5",
        "rectify_map.h5",
    ),
    "images": ("images/left/rectified", "images_rectified_left", "{name}_images_rectified_left", "images/left"),
    "timestamps": ("images/timestamps.txt", "{name}_image_timestamps.txt", "image_timestamps.txt", "timestamps.txt"),
    "exposure": (
        "images/left/exposure_timestamps.txt",
        "{name}_image_exposure_timestamps_left.txt",
        "image_exposure_timestamps_left.txt",
        "exposure_timestamps.txt",
    ),
    "calibration": ("calibration/cam_to_cam.yaml", "{name}_calibration/cam_to_cam.yaml", "cam_to_cam.yaml"),
    "labels": (LABELS_CSV,),
}
LAYOUT_FIX = (
    "point at a DSEC sequence folder (events/left/events.h5, images/left/rectified/, images/timestamps.txt, "
    "images/left/exposure_timestamps.txt, calibration/cam_to_cam.yaml) or the unzipped per-sequence downloads"
)


@dataclass(frozen=True)
class SequenceSummary:
    """What `dsecmod info` prints: sizes and rates of a sequence, read without decoding its events."""

    name: str
    path: Path
    n_events: int | None
    t_first_us: int | None
    t_last_us: int | None
    t_offset: int | None
    n_frames: int | None
    frame_interval_us: float | None
    exposure_ms: tuple[float, float, float] | None
    n_images: int
    n_boxes: int | None
    problems: tuple[str, ...]
    download: str | None = None  # what `dsecmod download` left: complete or partial (None: not a download)

    @property
    def duration_s(self) -> float | None:
        if self.t_first_us is None or self.t_last_us is None:
            return None
        return (self.t_last_us - self.t_first_us) / 1e6

    @property
    def event_rate_mev_s(self) -> float | None:
        d = self.duration_s
        return None if not d or self.n_events is None else self.n_events / d / 1e6


class Sequence:
    """A DSEC sequence folder; every file is found by `CANDIDATES` and opened on first use."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if not self.path.is_dir():
            raise DsecmodError("sequence folder not found", self.path, LAYOUT_FIX)
        self.name = Path(os.path.abspath(self.path)).name  # `.` or `seq/..` name the folder they are (a link its own)

    def find(self, what: str) -> Path | None:
        """Path of one of the sequence's files (`CANDIDATES` keys), or None when it is absent."""
        for pattern in CANDIDATES[what]:
            candidate = self.path / pattern.format(name=self.name)
            if candidate.exists():
                return candidate
        return None

    def require(self, what: str) -> Path:
        found = self.find(what)
        if found is None:
            tried = ", ".join(p.format(name=self.name) for p in CANDIDATES[what])
            raise DsecmodError(f"sequence has no {what} file (looked for {tried})", self.path, LAYOUT_FIX)
        return found

    def events(self) -> EventStream:
        """The left event camera's stream, its windows checked to lie on the sensor; the caller closes it (or uses
        `with`)."""
        return EventStream(self.require("events"), sensor=(EVENT_WIDTH, EVENT_HEIGHT))

    @cached_property
    def calibration(self) -> Calibration:
        return read_calibration(self.require("calibration"))

    @cached_property
    def rectify_map(self) -> RectifyMap:
        """From rectify_map.h5 when present, else rebuilt from the calibration."""
        found = self.find("rectify_map")
        if found is None:
            return RectifyMap.from_calibration(self.calibration)
        rectify_map = RectifyMap.from_h5(found)
        if rectify_map.xy.shape != (EVENT_HEIGHT, EVENT_WIDTH, 2):
            raise DsecmodError(
                f"rectify_map has shape {rectify_map.xy.shape}, the sensor needs ({EVENT_HEIGHT}, {EVENT_WIDTH}, 2)",
                found,
                "download this sequence's rectify_map.h5 again (or delete it: it is rebuilt from the calibration)",
            )
        return rectify_map

    @cached_property
    def frame_timing(self) -> FrameTiming:
        return read_frame_timing(self.require("timestamps"), self.require("exposure"))

    @cached_property
    def image_paths(self) -> list[Path]:
        """Rectified left RGB frames in order; their count must equal the timestamps'."""
        folder = self.require("images")
        paths = sorted(folder.glob("*.png"))
        n = self.frame_timing.n_frames
        if len(paths) != n:
            raise DsecmodError(
                f"{len(paths)} images but {n} timestamps in {self.require('timestamps')}",
                folder,
                "unzip the complete image archive of this sequence (one PNG per timestamp)",
            )
        return paths

    def image(self, index: int) -> np.ndarray:
        """Frame `index` as an RGB uint8 array (1080, 1440, 3)."""
        return read_rgb(self.image_paths[index])

    def summary(self) -> SequenceSummary:
        """Sizes, rates and problems; reads metadata and a few hundred sampled events only."""
        problems: list[str] = []
        n_events = t_first = t_last = t_offset = None
        try:
            with self.events() as stream:
                n_events, t_offset = stream.n_events, stream.t_offset
                if n_events:
                    t_first, t_last = stream.t_first_us, stream.t_last_us
                    problems += check_event_index(stream)
                else:
                    problems.append(f"{stream.path}: holds no events")
        except DsecmodError as exc:
            problems.append(str(exc))

        n_frames = interval = exposure = None
        try:
            timing = self.frame_timing
            n_frames = timing.n_frames
            interval = float(np.median(timing.interval_us)) if n_frames > 1 else None
            exp_ms = timing.exposure_us / 1000.0
            exposure = (float(exp_ms.min()), float(np.median(exp_ms)), float(exp_ms.max())) if n_frames else None
            if t_first is not None and t_last is not None and n_frames:
                outside = int(
                    np.count_nonzero((timing.exposure_start_us < t_first) | (timing.exposure_end_us > t_last))
                )
                if outside:
                    problems.append(f"{outside} of {n_frames} exposures lie outside the event stream's time span")
        except DsecmodError as exc:
            problems.append(str(exc))

        n_images = 0
        images = self.find("images")
        if images is None:
            problems.append(f"{self.path}: no rectified image folder ({', '.join(CANDIDATES['images'])})")
        else:
            pngs = sorted(images.glob("*.png"))
            n_images = len(pngs)
            if n_frames is not None and n_images != n_frames:
                problems.append(f"{images}: {n_images} images but {n_frames} timestamps")
            problems += [
                f"{png}: size {w}x{h}, DSEC's rectified RGB is {RGB_WIDTH}x{RGB_HEIGHT}"
                for png, (w, h) in odd_image_sizes(pngs)
            ]

        try:
            _ = self.calibration  # read for its checks
        except DsecmodError as exc:
            problems.append(str(exc))
        if self.find("rectify_map") is None:
            problems.append(f"{self.path}: no rectify_map.h5 (it will be rebuilt from the calibration)")
        else:
            try:
                _ = self.rectify_map  # read for its checks
            except DsecmodError as exc:
                problems.append(str(exc))

        partial = download_problem(self.path)
        if partial:
            problems.append(partial)
        labels = self.find("labels")
        n_boxes = sum(1 for _ in labels.open()) - 1 if labels else None
        return SequenceSummary(
            name=self.name,
            path=self.path,
            n_events=n_events,
            t_first_us=t_first,
            t_last_us=t_last,
            t_offset=t_offset,
            n_frames=n_frames,
            frame_interval_us=interval,
            exposure_ms=exposure,
            n_images=n_images,
            n_boxes=n_boxes,
            problems=tuple(problems),
            download=download_state(self.path),
        )


def check_event_index(stream: EventStream, samples: int = 128) -> list[str]:
    """Spot-check `ms_to_idx` and monotonic time at `samples` evenly spaced milliseconds.

    For sampled m, the events just before and at `ms_to_idx[m]` must satisfy t[i-1] < 1000*m <= t[i]; one
    sorted point read per sample keeps this cheap on files of any size.
    """
    try:
        ms = stream.ms_to_idx
    except DsecmodError as exc:
        return [str(exc)]
    m = np.unique(np.linspace(1, len(ms) - 1, min(samples, max(len(ms) - 1, 0))).astype(np.int64))
    idx = ms[m]
    keep = (idx > 0) & (idx < stream.n_events)
    m, idx = m[keep], idx[keep]
    if not len(idx):
        return []
    points = np.unique(np.concatenate([idx - 1, idx]))
    t = stream.read_points_t(points)
    lookup = dict(zip(points.tolist(), t.tolist()))
    before = np.array([lookup[i - 1] for i in idx.tolist()])
    at = np.array([lookup[i] for i in idx.tolist()])
    bad = np.count_nonzero((before >= 1000 * m) | (at < 1000 * m))
    if bad:
        return [f"{stream.path}: ms_to_idx disagrees with t at {bad} of {len(m)} sampled milliseconds"]
    if np.any(np.diff(t) < 0):
        return [f"{stream.path}: event timestamps are not non-decreasing (sampled)"]
    return []


def odd_image_sizes(paths: Iterable[Path]) -> list[tuple[Path, tuple[int, int]]]:
    """The images of `paths` that are not DSEC's 1440x1080, with their sizes, from the PNG headers (24 bytes an
    image): an odd frame would otherwise be warped into a wrong alignment without a word."""
    sizes = ((path, png_dimensions(path, "unzip the image archive again")) for path in paths)
    return [(path, size) for path, size in sizes if size != (RGB_WIDTH, RGB_HEIGHT)]
