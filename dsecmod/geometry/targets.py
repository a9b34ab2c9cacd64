"""The event-camera frames RGB and events can be brought into, and the RGB warp's interpolations, by name.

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
