"""The choices of the evaluation protocol, by name: NMS modes and what a detection on a static object counts as.

Kept free of numpy and numba so that the command line can offer them without importing the kernels.
"""

from __future__ import annotations

from typing import Literal, get_args

NmsMode = Literal["soft", "hard", "none"]
StaticPolicy = Literal["false-positive", "ignore"]

NMS_MODES: tuple[NmsMode, ...] = get_args(NmsMode)
STATIC_POLICIES: tuple[StaticPolicy, ...] = get_args(StaticPolicy)
