"""The typed records of a frame sample's JSON members and of a clip: `FrameLabels` (labels.json), `FrameMeta`
(meta.json, with its `WindowMeta`), and what a clip's frames make together, `ClipLabels` and `ClipMeta`. A frame
record's `to_json` writes the member's bytes (compact, keys sorted) and `from_json` reads them back; times are
microseconds of the sequence's clock (`*_us`)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

BOX_COLUMNS = ("x1", "y1", "x2", "y2")


def json_bytes(content: Mapping[str, Any]) -> bytes:
    """A .json member: compact, keys sorted."""
    return json.dumps(content, sort_keys=True, separators=(",", ":")).encode()


def _json(data: bytes | memoryview) -> dict[str, Any]:
    content = json.loads(bytes(data))
    if not isinstance(content, dict):
        raise TypeError(f"a JSON member holds a {type(content).__name__}, not an object")
    return content


@dataclass(frozen=True, eq=False)
class FrameLabels:
    """labels.json of one frame: its n boxes, in the order of the labels table (by track id)."""

    boxes: np.ndarray  # (n, 4) float64 x1, y1, x2, y2 in pixels of the target frame, 2 decimals
    classes: tuple[str, ...]  # (n,) taxonomy class names
    class_ids: np.ndarray  # (n,) int64 positions in the taxonomy's classes
    track_ids: np.ndarray  # (n,) int64; -1 for a box without a track
    moving: np.ndarray  # (n,) bool

    def __len__(self) -> int:
        return len(self.classes)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, FrameLabels):
            return NotImplemented
        return self.classes == other.classes and all(
            np.array_equal(getattr(self, n), getattr(other, n)) for n in ("boxes", "class_ids", "track_ids", "moving")
        )

    __hash__ = None  # type: ignore[assignment]  # holds arrays

    @classmethod
    def of(
        cls,
        boxes: Sequence[Sequence[float]] | np.ndarray,
        classes: Sequence[str],
        class_ids: Sequence[int] | np.ndarray,
        track_ids: Sequence[int] | np.ndarray,
        moving: Sequence[bool | int] | np.ndarray,
    ) -> FrameLabels:
        """The record from lists or arrays, in the fields' dtypes."""
        return cls(
            np.asarray(boxes, np.float64).reshape(-1, 4),
            tuple(str(c) for c in classes),
            np.asarray(class_ids, np.int64).reshape(-1),
            np.asarray(track_ids, np.int64).reshape(-1),
            np.asarray(moving, bool).reshape(-1),
        )

    @classmethod
    def from_table(cls, rows: np.ndarray, classes: tuple[str, ...]) -> FrameLabels:
        """The labels of one frame's rows of a canonical labels table; `classes` the taxonomy's."""
        names = [str(c) for c in rows["class"]]
        return cls.of(
            [[round(float(r[c]), 2) for c in BOX_COLUMNS] for r in rows],
            names,
            [classes.index(c) for c in names],
            rows["track_id"],
            rows["moving"],
        )

    def to_dict(self) -> dict[str, list[Any]]:
        """labels.json's content: boxes [x1, y1, x2, y2], classes, class_ids, track_ids, moving (0/1)."""
        return {
            "boxes": self.boxes.tolist(),
            "classes": list(self.classes),
            "class_ids": self.class_ids.tolist(),
            "track_ids": self.track_ids.tolist(),
            "moving": self.moving.astype(int).tolist(),
        }

    def to_json(self) -> bytes:
        """The labels.json member's bytes."""
        return json_bytes(self.to_dict())

    @classmethod
    def from_dict(cls, content: Mapping[str, Any]) -> FrameLabels:
        """The record of labels.json's content (KeyError, TypeError or ValueError where it is not one)."""
        return cls.of(*(content[n] for n in ("boxes", "classes", "class_ids", "track_ids", "moving")))

    @classmethod
    def from_json(cls, data: bytes | memoryview) -> FrameLabels:
        """The record of a labels.json member (KeyError, TypeError or ValueError where it is not one)."""
        return cls.from_dict(_json(data))


@dataclass(frozen=True)
class WindowMeta:
    """One event window of a frame: its bounds and event count."""

    t0_us: int
    t1_us: int
    events: int


WINDOW_FIELDS = ("t0_us", "t1_us", "events")
FRAME_TIMES = ("t_us", "exposure_start_us", "exposure_end_us")


@dataclass(frozen=True)
class FrameMeta:
    """meta.json of one frame: its sequence, split part, illumination, frame index and times, each window's bounds
    and event count, the converted target frame and representation, and `clip`: whether a clip starts at this
    frame in this shard."""

    sequence: str
    split: str
    illumination: str | None
    frame: int
    t_us: int
    exposure_start_us: int
    exposure_end_us: int
    windows: dict[str, WindowMeta]
    target: str
    representation: str
    clip: bool

    def to_dict(self) -> dict[str, Any]:
        """meta.json's content."""
        return {
            "sequence": self.sequence,
            "split": self.split,
            "illumination": self.illumination,
            "frame": self.frame,
            "t_us": self.t_us,
            "exposure_start_us": self.exposure_start_us,
            "exposure_end_us": self.exposure_end_us,
            "windows": {w: {n: getattr(m, n) for n in WINDOW_FIELDS} for w, m in self.windows.items()},
            "target": self.target,
            "representation": self.representation,
            "clip": self.clip,
        }

    def to_json(self) -> bytes:
        """The meta.json member's bytes."""
        return json_bytes(self.to_dict())

    @classmethod
    def from_json(cls, data: bytes | memoryview) -> FrameMeta:
        """The record of a meta.json member (KeyError, TypeError or ValueError where it is not one)."""
        return cls.from_dict(_json(data))

    @classmethod
    def from_dict(cls, c: Mapping[str, Any]) -> FrameMeta:
        """The record of meta.json's content (KeyError, TypeError or ValueError where it is not one)."""
        return cls(
            sequence=c["sequence"],
            split=c["split"],
            illumination=c["illumination"],
            frame=c["frame"],
            t_us=c["t_us"],
            exposure_start_us=c["exposure_start_us"],
            exposure_end_us=c["exposure_end_us"],
            windows={w: WindowMeta(**{n: m[n] for n in WINDOW_FIELDS}) for w, m in c["windows"].items()},
            target=c["target"],
            representation=c["representation"],
            clip=c["clip"],
        )


@dataclass(frozen=True)
class ClipLabels:
    """A clip's labels: its frame indices and each frame's labels."""

    frames: tuple[int, ...]
    per_frame: tuple[FrameLabels, ...]

    @classmethod
    def of(cls, frames: Sequence[int], per_frame: Sequence[FrameLabels]) -> ClipLabels:
        """The record from its frames and their labels, in clip order."""
        return cls(tuple(int(f) for f in frames), tuple(per_frame))


@dataclass(frozen=True)
class ClipWindows:
    """One event window over a clip: each frame's bounds and event count, in clip order."""

    t0_us: tuple[int, ...]
    t1_us: tuple[int, ...]
    events: tuple[int, ...]


@dataclass(frozen=True)
class ClipMeta:
    """A clip's meta from its frames' meta.json: sequence, split, illumination, key frame, and per clip frame its
    index, times and window bounds; target and representation."""

    sequence: str
    split: str
    illumination: str | None
    key_frame: int
    frames: tuple[int, ...]
    t_us: tuple[int, ...]
    exposure_start_us: tuple[int, ...]
    exposure_end_us: tuple[int, ...]
    windows: dict[str, ClipWindows]
    target: str
    representation: str

    @classmethod
    def of(cls, per_frame: Sequence[FrameMeta]) -> ClipMeta:
        """The clip of these consecutive frames (the first is its key frame)."""
        first = per_frame[0]
        return cls(
            sequence=first.sequence,
            split=first.split,
            illumination=first.illumination,
            key_frame=first.frame,
            frames=tuple(m.frame for m in per_frame),
            t_us=tuple(m.t_us for m in per_frame),
            exposure_start_us=tuple(m.exposure_start_us for m in per_frame),
            exposure_end_us=tuple(m.exposure_end_us for m in per_frame),
            windows={
                w: ClipWindows(*(tuple(getattr(m.windows[w], n) for m in per_frame) for n in WINDOW_FIELDS))
                for w in first.windows
            },
            target=first.target,
            representation=first.representation,
        )

    def to_dict(self) -> dict[str, Any]:
        """The clip meta as plain JSON-able content (lists for the per-frame values)."""
        return {
            "sequence": self.sequence,
            "split": self.split,
            "illumination": self.illumination,
            "key_frame": self.key_frame,
            "frames": list(self.frames),
            **{n: list(getattr(self, n)) for n in FRAME_TIMES},
            "windows": {w: {n: list(getattr(m, n)) for n in WINDOW_FIELDS} for w, m in self.windows.items()},
            "target": self.target,
            "representation": self.representation,
        }
