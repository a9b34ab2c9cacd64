"""Event windows per RGB frame: (anchor, duration) pairs, configured in YAML.

An anchor is a per-frame instant (`exposure_end`, `exposure_start` or `image_time`); a duration is `exposure`,
`interval` (t_i - t_{i-1}; frame 0 uses t_1 - t_0), a multiple of either (`2*exposure`), or fixed (`15ms`,
`500us`). A window is [anchor - duration, anchor). Presets live in annotations/windows/*.yaml.
Windows take any `FrameTimes` (e.g. `dsecmod.dsec.FrameTiming`), so events/ imports nothing from dsec/.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import cache
from typing import Any, Protocol

import numpy as np

from dsecmod.errors import DsecmodError
from dsecmod.files import load_annotation

ANCHORS = ("exposure_end", "exposure_start", "image_time")
_DURATION = re.compile(
    r"^\s*(?:(?P<k>\d+(?:\.\d+)?)\s*\*\s*)?(?P<what>exposure|interval)\s*$"
    r"|^\s*(?P<n>\d+(?:\.\d+)?)\s*(?P<unit>ms|us)\s*$"
)


class FrameTimes(Protocol):
    """What a window needs of a sequence's frames: per frame the image time and exposure, absolute microseconds."""

    @property
    def timestamps_us(self) -> np.ndarray: ...

    @property
    def exposure_start_us(self) -> np.ndarray: ...

    @property
    def exposure_end_us(self) -> np.ndarray: ...

    @property
    def exposure_us(self) -> np.ndarray: ...

    @property
    def n_frames(self) -> int: ...


WINDOW_FIX = "use durations like 'exposure', '2*exposure', 'interval', '15ms' and anchors " + ", ".join(ANCHORS)


@dataclass(frozen=True)
class WindowSpec:
    """One named window: [anchor - duration, anchor) for every frame."""

    name: str
    anchor: str
    duration: str

    def __post_init__(self) -> None:
        if self.anchor not in ANCHORS:
            raise DsecmodError(f"window '{self.name}' has unknown anchor '{self.anchor}'", fix=WINDOW_FIX)
        if not _DURATION.match(str(self.duration)):
            raise DsecmodError(f"window '{self.name}' has unreadable duration '{self.duration}'", fix=WINDOW_FIX)
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", self.name):
            raise DsecmodError(f"window name '{self.name}' must be an identifier", fix="use letters, digits and _")

    def bounds(self, timing: FrameTimes) -> tuple[np.ndarray, np.ndarray]:
        """(t0, t1) int64 absolute microseconds per frame."""
        anchor = {
            "exposure_end": timing.exposure_end_us,
            "exposure_start": timing.exposure_start_us,
            "image_time": timing.timestamps_us,
        }[self.anchor].astype(np.int64)
        m = _DURATION.match(str(self.duration))
        assert m is not None
        if m.group("what"):
            k = float(m.group("k") or 1)
            base = timing.exposure_us if m.group("what") == "exposure" else frame_intervals(timing)
            duration = np.round(k * base.astype(np.float64)).astype(np.int64)
        else:
            n = float(m.group("n")) * (1000 if m.group("unit") == "ms" else 1)
            duration = np.full(timing.n_frames, int(round(n)), np.int64)
        return anchor - duration, anchor


def frame_intervals(timing: FrameTimes) -> np.ndarray:
    """t_i - t_{i-1} per frame; frame 0 uses t_1 - t_0."""
    ts = timing.timestamps_us.astype(np.int64)
    if len(ts) < 2:
        raise DsecmodError("an 'interval' window needs at least two frames", fix="convert more frames")
    return np.concatenate([[ts[1] - ts[0]], np.diff(ts)])


def windows_from_config(value: str | list[dict[str, Any]]) -> tuple[WindowSpec, ...]:
    """A preset name (annotations/windows/<name>.yaml) or an explicit list of {name, anchor, duration}."""
    entries = load_window_preset(value) if isinstance(value, str) else value
    try:
        specs = tuple(
            WindowSpec(name=str(e["name"]), anchor=str(e["anchor"]), duration=str(e["duration"])) for e in entries
        )
    except (KeyError, TypeError):
        raise DsecmodError("each window needs name, anchor and duration", fix=WINDOW_FIX) from None
    names = [s.name for s in specs]
    if not specs or len(set(names)) != len(names):
        raise DsecmodError(f"windows must be a non-empty list of distinct names, got {names}", fix=WINDOW_FIX)
    return specs


@cache
def load_window_preset(name: str) -> list[dict[str, Any]]:
    """The window entries of preset `name` (annotations/windows/<name>.yaml); an unknown name is a DsecmodError listing
    the known ones."""
    return list(load_annotation("windows", name, "window preset")["windows"])
