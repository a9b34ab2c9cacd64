"""The event-camera frames RGB and events can be brought into, and the RGB warp's interpolations, by name; and the
frame space labels.yaml records for boxes in each of them.

Kept apart from `align` (OpenCV, numba) so that the command line can offer them without importing either.
"""

from __future__ import annotations

from typing import Literal, get_args

Target = Literal["rectified", "distorted"]
Interpolation = Literal["linear", "cubic"]

TARGETS: tuple[Target, ...] = get_args(Target)
INTERPOLATION_NAMES: tuple[Interpolation, ...] = get_args(Interpolation)
# "auto": each target's reference pipeline. Into the rectified frame DSEC-MOD warps with cv2.warpPerspective's
# default (linear); into the distorted frame DSEC-Detection remaps with INTER_CUBIC.
AUTO_INTERPOLATION: dict[Target, Interpolation] = {"rectified": "linear", "distorted": "cubic"}

RECTIFIED_EVENT_FRAME = "rectified-event-640x480"
"""labels.yaml's frame_space of boxes in the rectified left event frame (camRect0): the canonical labels' default."""
DISTORTED_EVENT_FRAME = "distorted-event-640x480"
"""labels.yaml's frame_space of boxes in the raw event sensor's frame (cam0), as DSEC-Detection's."""
FRAME_SPACES: dict[str, Target] = {RECTIFIED_EVENT_FRAME: "rectified", DISTORTED_EVENT_FRAME: "distorted"}
"""Each frame space by name -> the target it is in."""
TARGET_FRAME_SPACES: dict[Target, str] = {target: space for space, target in FRAME_SPACES.items()}
"""Each target -> the frame space of boxes in it."""
