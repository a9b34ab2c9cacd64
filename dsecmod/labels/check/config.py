"""The rules' thresholds: `CheckConfig`, read from annotations/checks.yaml overlaid by a user's YAML."""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import get_type_hints

import yaml

from dsecmod.errors import DsecmodError
from dsecmod.events.windows import load_window_preset
from dsecmod.records import load_config


@dataclass(frozen=True)
class CheckConfig:
    """The thresholds of the rules; see annotations/checks.yaml for each key's meaning and default."""

    box_outside_tolerance_px: float
    min_box_w_px: float
    min_box_h_px: float
    duplicate_iou: float
    min_track_frames: int
    max_track_gap_frames: int
    jump_min_iou: float
    jump_max_size_ratio: float
    min_moving_classes: int
    split: str
    event_window: str
    empty_box_max_active_fraction: float
    missed_cell_px: int
    missed_background_frames: int
    missed_background_percentile: float
    missed_ratio: float
    missed_min_excess_per_px: float
    missed_cluster_min_events: float
    missed_cluster_min_area_px: float
    motion_labelled_fraction: float
    motion_threshold: float
    motion_uncertain_band: float


def load_check_config(path: Path | None = None) -> CheckConfig:
    """annotations/checks.yaml overlaid by the YAML mapping at `path`, through the one config loader
    (`records.load_config`): an unknown key or a value of the wrong type is one DsecmodError naming `path`."""
    defaults = yaml.safe_load((resources.files("dsecmod.annotations") / "checks.yaml").read_text())
    numbers = {name: _as_float for name, hint in get_type_hints(CheckConfig).items() if hint is float}
    config = load_config(CheckConfig, path, "check thresholds", defaults=defaults, parsers=numbers)
    known = [w["name"] for w in load_window_preset("dsec-mod")]
    if config.event_window not in known:
        raise DsecmodError(
            f"event_window '{config.event_window}' is not a dsec-mod window", path, f"use one of {', '.join(known)}"
        )
    return config


def _as_float(value: object) -> object:
    """An integer written for a number (`min_box_w_px: 3`) is that number; anything else goes to the type check."""
    return float(value) if isinstance(value, int) and not isinstance(value, bool) else value
