"""The rules' thresholds: `CheckConfig`, read from annotations/checks.yaml overlaid by a user's YAML."""

from __future__ import annotations

from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path

import yaml

from dsecmod.errors import DsecmodError
from dsecmod.events.windows import load_window_preset
from dsecmod.files import read_yaml_mapping

CHECKS_FIX = "use the keys of annotations/checks.yaml with values of the same type"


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
    """annotations/checks.yaml overlaid by the YAML mapping at `path`: unknown keys or wrong types -> DsecmodError."""
    values = yaml.safe_load((resources.files("dsecmod.annotations") / "checks.yaml").read_text())
    if path is not None:
        for key, value in read_yaml_mapping(path, "check thresholds", CHECKS_FIX).items():
            if key not in values:
                raise DsecmodError(f"unknown check setting '{key}'", path, f"use one of {', '.join(values)}")
            values[key] = _typed(key, value, values[key], path)
    known = [w["name"] for w in load_window_preset("dsec-mod")]
    if values["event_window"] not in known:
        raise DsecmodError(
            f"event_window '{values['event_window']}' is not a dsec-mod window", path, f"use one of {', '.join(known)}"
        )
    return CheckConfig(**{f.name: values[f.name] for f in fields(CheckConfig)})


def _typed(key: str, value: object, default: object, path: Path) -> object:
    """`value` in the type of the default (an int is a valid float), else DsecmodError."""
    if isinstance(default, str) and isinstance(value, str):
        return value
    if not isinstance(default, str) and isinstance(value, int | float) and not isinstance(value, bool):
        if isinstance(default, float):
            return float(value)
        if isinstance(value, int):
            return value
    expected = {str: "text", int: "an integer", float: "a number"}[type(default)]
    raise DsecmodError(f"'{key}' is {value!r}, expected {expected}", path, CHECKS_FIX)
