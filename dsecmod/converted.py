"""The converted DSEC-MOD sequence (`OUT/<seq>/` as `dsecmod convert` writes it): its one schema, which the writer
(convert) and every reader (review, export, the torch datasets, evaluation, labels check) go through.

The layout: `meta.yaml` (`ConvertedMeta`), `frames.csv` (`FrameRecord`: `FRAME_COLUMNS`, then `WINDOW_COLUMNS` per
window), `rgb/<frame:06d>.png` (640x480 aligned RGB), `events.h5` (one dataset per window, named as the window,
(rows, C, 480, 640)) and, where the sequence had labels, the canonical labels.csv + labels.yaml
(`dsecmod.labels.canonical`). Rows are the converted frames in order (row i of frames.csv is row i of every
events.h5 dataset); `frame` is the original 0-based DSEC frame index, which names the RGB PNG and is the `frame` of
labels.csv. This module imports nothing of labels/, so labels/ may read converted sequences.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, fields
from functools import cached_property
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import yaml

from dsecmod.dsec.h5 import open_h5, translate_read_error
from dsecmod.dsec.images import read_rgb, whole_png_size
from dsecmod.errors import DsecmodError
from dsecmod.files import OUTPUT_ERRNOS, read_input_bytes, read_yaml_mapping
from dsecmod.geometry.targets import Target
from dsecmod.records import RecordError, record_from_data

META_FILE = "meta.yaml"
FRAMES_FILE = "frames.csv"
EVENTS_FILE = "events.h5"
RGB_DIR = "rgb"
FRAME_COLUMNS = ("frame", "t_us", "exposure_start_us", "exposure_end_us")
WINDOW_COLUMNS = ("t0_us", "t1_us", "events")  # per window w: w_t0_us, w_t1_us, w_events
CONVERT_FIX = "convert the raw sequence first: dsecmod convert SEQ_DIR --out OUT"
AGAIN_FIX = "convert the sequence again"


def rgb_name(frame: int) -> str:
    """The file name of original frame `frame` in rgb/."""
    return f"{frame:06d}.png"


@dataclass(frozen=True)
class FrameRecord:
    """frames.csv as columns: per row the original frame index, image time, exposure and each window's bounds and
    event count (before rectification), windows in meta.yaml's order."""

    frame: np.ndarray  # int64 (rows,)
    t_us: np.ndarray
    exposure_start_us: np.ndarray
    exposure_end_us: np.ndarray
    window_t0_us: dict[str, np.ndarray]
    window_t1_us: dict[str, np.ndarray]
    window_events: dict[str, np.ndarray]

    def csv_bytes(self) -> bytes:
        """The frames.csv file."""
        windows = tuple(self.window_t0_us)
        columns = [self.frame, self.t_us, self.exposure_start_us, self.exposure_end_us]
        for w in windows:
            columns += [self.window_t0_us[w], self.window_t1_us[w], self.window_events[w]]
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow([*FRAME_COLUMNS, *(f"{w}_{k}" for w in windows for k in WINDOW_COLUMNS)])
        writer.writerows(np.stack(columns, axis=1).astype(np.int64).tolist())
        return out.getvalue().encode()

    @classmethod
    def read(cls, path: Path, windows: tuple[str, ...]) -> FrameRecord:
        """frames.csv at `path`, with the columns of `windows`."""
        try:
            reader = csv.reader(io.StringIO(read_input_bytes(path, AGAIN_FIX).decode()))
            header = next(reader, [])
            rows = np.array([[int(v) for v in row] for row in reader], dtype=np.int64).reshape(-1, len(header))
        except (ValueError, csv.Error):  # UnicodeDecodeError is a ValueError
            raise DsecmodError(
                "frames.csv holds a non-integer value, a short row or bytes that are not text", path, AGAIN_FIX
            ) from None
        col = {name: rows[:, i] for i, name in enumerate(header)}
        try:
            return cls(
                frame=col["frame"],
                t_us=col["t_us"],
                exposure_start_us=col["exposure_start_us"],
                exposure_end_us=col["exposure_end_us"],
                window_t0_us={w: col[f"{w}_t0_us"] for w in windows},
                window_t1_us={w: col[f"{w}_t1_us"] for w in windows},
                window_events={w: col[f"{w}_events"] for w in windows},
            )
        except KeyError as exc:
            raise DsecmodError(f"frames.csv lacks column {exc}", path, AGAIN_FIX) from None


@dataclass(frozen=True)
class ConvertedMeta:
    """meta.yaml: what was converted from where, with which config, and what came out. Written in field order;
    read back checked against the field types."""

    dsecmod: str  # the version that converted it
    sequence: str
    source: str  # the raw sequence folder
    illumination: str | None
    config_hash: str
    run_key: str  # config, source files and frame range: convert redoes a sequence whose run key changed
    source_fingerprint: str
    config: dict[str, Any]  # ConvertConfig.to_dict()
    target: Target
    homography_rgb_rect_to_event_rect: list[list[float]]
    calibration: dict[str, list[list[float]]]  # camRect0_K, camRect1_K, T_10
    source_sizes: dict[str, list[int]]  # rgb, events: [width, height]
    output_size: list[int]  # [width, height]
    first_frame: int
    last_frame: int
    windows: tuple[str, ...]  # events.h5 datasets and frames.csv window columns, in order
    representation: str
    frames: int  # rows
    events_in_windows: dict[str, int]  # per window, events summed over rows (before rectification)

    def yaml_bytes(self) -> bytes:
        """The meta.yaml file."""
        data = {f.name: getattr(self, f.name) for f in fields(self)}
        return yaml.safe_dump({**data, "windows": list(self.windows)}, sort_keys=False).encode()

    @classmethod
    def read(cls, folder: Path) -> ConvertedMeta:
        """meta.yaml of the converted sequence in `folder`; a missing key or a value of the wrong type is an error
        naming the file."""
        path = folder / META_FILE
        data = read_yaml_mapping(path, "meta.yaml", AGAIN_FIX)
        try:
            return record_from_data(cls, data)
        except RecordError as exc:
            raise DsecmodError(f"meta.yaml is malformed: {exc}", path, AGAIN_FIX) from None


@dataclass(frozen=True)
class ConvertedSequence:
    """A finished converted sequence; `open` checks that it is one."""

    folder: Path
    meta: ConvertedMeta

    @classmethod
    def open(cls, folder: str | Path) -> ConvertedSequence:
        folder = Path(folder)
        if not (folder / META_FILE).is_file():
            raise DsecmodError("not a converted sequence (no meta.yaml)", folder, CONVERT_FIX)
        for needed in (FRAMES_FILE, EVENTS_FILE, RGB_DIR):
            if not (folder / needed).exists():
                raise DsecmodError(
                    f"converted sequence lacks {needed}",
                    folder / needed,
                    "convert it again (a finished conversion always has it)",
                )
        return cls(folder, ConvertedMeta.read(folder))

    @property
    def name(self) -> str:
        return self.meta.sequence

    @property
    def window_names(self) -> tuple[str, ...]:
        return self.meta.windows

    @property
    def target(self) -> Target:
        return self.meta.target

    @property
    def illumination(self) -> str | None:
        return self.meta.illumination or None

    @property
    def n_frames(self) -> int:
        return len(self.frames.frame)

    @cached_property
    def frames(self) -> FrameRecord:
        return FrameRecord.read(self.folder / FRAMES_FILE, self.window_names)

    def row_of(self, frame: int) -> int:
        """The row of original frame index `frame`."""
        rows = np.flatnonzero(self.frames.frame == frame)
        if not len(rows):
            raise DsecmodError(
                f"frame {frame} was not converted",
                self.folder / FRAMES_FILE,
                f"use a frame in {self.frames.frame[0]}..{self.frames.frame[-1]}",
            )
        return int(rows[0])

    def rgb_path(self, row: int) -> Path:
        return self.folder / RGB_DIR / rgb_name(int(self.frames.frame[row]))

    def rgb(self, row: int) -> np.ndarray:
        """The aligned RGB of `row`, (480, 640, 3) uint8 in RGB order."""
        return read_rgb(self.rgb_path(row))

    @property
    def events_path(self) -> Path:
        return self.folder / EVENTS_FILE

    @contextmanager
    def events(self) -> Iterator[h5py.File]:
        """events.h5, opened once for many reads: `f[window][row]` is one (C, 480, 640) tensor. A read of damaged
        bytes inside the block is one DsecmodError naming events.h5 (an error writing an output stays itself)."""
        with open_h5(self.events_path, "converted events") as f:
            try:
                yield f
            except OSError as exc:
                if exc.errno in OUTPUT_ERRNOS or exc.filename is not None:
                    raise
                raise translate_read_error(exc, self.events_path, "converted events", AGAIN_FIX) from None

    def check_whole(self) -> np.ndarray:
        """Check what an export reads besides meta.yaml: frames.csv holds rows, as many as meta.yaml says and as
        every events.h5 window holds, and every RGB PNG is whole (`whole_png_size`); returns each row's PNG size. A
        damaged sequence would otherwise give fewer samples, or shards holding cut PNGs hashed as good."""
        rows, frames_path = self.n_frames, self.folder / FRAMES_FILE
        if rows == 0:
            raise DsecmodError("frames.csv holds no frame", frames_path, AGAIN_FIX)
        if rows != self.meta.frames:
            raise DsecmodError(
                f"frames.csv holds {rows} rows, meta.yaml says {self.meta.frames}", frames_path, AGAIN_FIX
            )
        with self.events() as f:
            for w in self.window_names:
                held = len(f[w]) if w in f else None
                if held != rows:
                    what = f"holds {held} rows of window '{w}'" if held is not None else f"lacks window '{w}'"
                    raise DsecmodError(f"events.h5 {what}, frames.csv {rows} rows", self.events_path, AGAIN_FIX)
        return np.array([whole_png_size(self.rgb_path(r), AGAIN_FIX) for r in range(rows)], np.int64)

    def windows(self, row: int, names: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
        """The window tensors of one row (opens events.h5 for this read only; use `events()` for many)."""
        with self.events() as f:
            return {w: f[w][row] for w in (names or self.window_names)}


def _lacks_meta(folder: Path) -> bool:
    """A folder holding converted files but no meta.yaml (which a finished conversion always writes)."""
    return not (folder / META_FILE).exists() and any((folder / n).exists() for n in (FRAMES_FILE, EVENTS_FILE))


def find_converted(root: str | Path) -> list[ConvertedSequence]:
    """`root` itself when it is a converted sequence, else every converted sequence directly under it, by name.
    Unfinished conversions (`.name.partial`) are skipped; a sequence folder without its meta.yaml is an error."""
    root = Path(root)
    if (root / META_FILE).is_file():
        return [ConvertedSequence.open(root)]
    if root.is_dir():
        folders = [p for p in sorted(root.iterdir()) if p.is_dir() and not p.name.startswith(".")]
        for folder in [root, *folders]:
            if _lacks_meta(folder):
                raise DsecmodError("converted sequence lacks meta.yaml", folder / META_FILE, AGAIN_FIX)
        found = [ConvertedSequence.open(p) for p in folders if (p / META_FILE).is_file()]
        if found:
            return found
    raise DsecmodError("no converted sequences found", root, CONVERT_FIX)
