"""Reading a converted DSEC-MOD sequence (`OUT/<seq>/` as `dsecmod convert` writes it): the one module that review,
export, the torch datasets and evaluation open it through.

Rows are the converted frames in order (row i of frames.csv is row i of every events.h5 dataset); `frame` is the
original 0-based DSEC frame index, which names the RGB PNG and is the `frame` of labels.csv.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import h5py
import numpy as np
import yaml

from dsecmod.dsec.h5 import open_h5
from dsecmod.dsec.images import read_rgb
from dsecmod.errors import DsecmodError
from dsecmod.labels.canonical import LabelsMeta, empty_labels, read_labels

CONVERT_FIX = "convert the raw sequence first: dsecmod convert SEQ_DIR --out OUT"


@dataclass(frozen=True)
class FrameRecord:
    """frames.csv as columns: per row the original frame index, image time, exposure and each window's bounds."""

    frame: np.ndarray  # int64 (rows,)
    t_us: np.ndarray
    exposure_start_us: np.ndarray
    exposure_end_us: np.ndarray
    window_t0_us: dict[str, np.ndarray]
    window_t1_us: dict[str, np.ndarray]
    window_events: dict[str, np.ndarray]


@dataclass(frozen=True)
class ConvertedSequence:
    """A finished converted sequence; `open` checks that it is one."""

    folder: Path
    meta: dict

    @classmethod
    def open(cls, folder: str | Path) -> "ConvertedSequence":
        folder = Path(folder)
        meta_path = folder / "meta.yaml"
        if not meta_path.is_file():
            raise DsecmodError("not a converted sequence (no meta.yaml)", folder, CONVERT_FIX)
        for needed in ("frames.csv", "events.h5", "rgb"):
            if not (folder / needed).exists():
                raise DsecmodError(f"converted sequence lacks {needed}", folder / needed,
                                   "convert it again (a finished conversion always has it)")
        try:
            meta = yaml.safe_load(meta_path.read_text())
        except yaml.YAMLError as exc:
            raise DsecmodError(f"meta.yaml is not valid YAML ({exc.__class__.__name__})", meta_path,
                               "convert the sequence again") from None
        if not isinstance(meta, dict) or "windows" not in meta or "frames" not in meta:
            raise DsecmodError("meta.yaml lacks windows/frames", meta_path, "convert the sequence again")
        return cls(folder, meta)

    @property
    def name(self) -> str:
        return str(self.meta.get("sequence", self.folder.name))

    @property
    def window_names(self) -> tuple[str, ...]:
        return tuple(self.meta["windows"])

    @property
    def target(self) -> str:
        return str(self.meta.get("target", "rectified"))

    @property
    def illumination(self) -> str | None:
        value = self.meta.get("illumination")
        return str(value) if value else None

    @property
    def n_frames(self) -> int:
        return len(self.frames.frame)

    @cached_property
    def frames(self) -> FrameRecord:
        path = self.folder / "frames.csv"
        with path.open(newline="") as f:
            reader = csv.reader(f)
            header = next(reader, [])
            rows = np.array([[int(v) for v in row] for row in reader], dtype=np.int64).reshape(-1, len(header))
        col = {name: rows[:, i] for i, name in enumerate(header)}
        try:
            return FrameRecord(
                frame=col["frame"], t_us=col["t_us"], exposure_start_us=col["exposure_start_us"],
                exposure_end_us=col["exposure_end_us"],
                window_t0_us={w: col[f"{w}_t0_us"] for w in self.window_names},
                window_t1_us={w: col[f"{w}_t1_us"] for w in self.window_names},
                window_events={w: col[f"{w}_events"] for w in self.window_names},
            )
        except KeyError as exc:
            raise DsecmodError(f"frames.csv lacks column {exc}", path, "convert the sequence again") from None

    def row_of(self, frame: int) -> int:
        """The row of original frame index `frame`."""
        rows = np.flatnonzero(self.frames.frame == frame)
        if not len(rows):
            raise DsecmodError(f"frame {frame} was not converted", self.folder / "frames.csv",
                               f"use a frame in {self.frames.frame[0]}..{self.frames.frame[-1]}")
        return int(rows[0])

    def rgb_path(self, row: int) -> Path:
        return self.folder / "rgb" / f"{int(self.frames.frame[row]):06d}.png"

    def rgb(self, row: int) -> np.ndarray:
        """The aligned RGB of `row`, (480, 640, 3) uint8 in RGB order."""
        return read_rgb(self.rgb_path(row))

    @contextmanager
    def events(self) -> Iterator[h5py.File]:
        """events.h5, opened once for many reads: `f[window][row]` is one (C, 480, 640) tensor."""
        with open_h5(self.folder / "events.h5", "converted events") as f:
            yield f

    def windows(self, row: int, names: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
        """The window tensors of one row (opens events.h5 for this read only; use `events()` for many)."""
        with self.events() as f:
            return {w: f[w][row] for w in (names or self.window_names)}

    def labels(self) -> tuple[np.ndarray, LabelsMeta | None]:
        """The carried-over labels (empty when the sequence had none)."""
        if not (self.folder / "labels.csv").is_file():
            return empty_labels(), None
        return read_labels(self.folder)


def find_converted(root: str | Path) -> list[ConvertedSequence]:
    """`root` itself when it is a converted sequence, else every converted sequence directly under it, by name.
    Unfinished conversions (`.name.partial`) are skipped."""
    root = Path(root)
    if (root / "meta.yaml").is_file():
        return [ConvertedSequence.open(root)]
    if root.is_dir():
        found = [ConvertedSequence.open(p.parent) for p in sorted(root.glob("*/meta.yaml"))
                 if not p.parent.name.startswith(".")]
        if found:
            return found
    raise DsecmodError("no converted sequences found", root, CONVERT_FIX)
