"""DSEC's rectified RGB frames: 8-bit PNG, read and written with OpenCV, RGB channel order in memory."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from dsecmod.errors import DsecmodError
from dsecmod.files import write_bytes_atomic


def read_rgb(path: str | Path) -> np.ndarray:
    """An RGB uint8 (H, W, 3) image from a PNG or JPEG file."""
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DsecmodError("image is missing or cannot be decoded", path, "check the file, or unzip the images again")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def write_rgb_png(path: str | Path, rgb: np.ndarray) -> None:
    """Write an RGB uint8 image as PNG with OpenCV's default settings: with OpenCV 5 they are 1.7x faster than
    asking for zlib level 1 explicitly, for 4 % more bytes (tools/bench/bench_png.py). Atomic."""
    ok, data = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise DsecmodError("image could not be encoded", path, "pass an 8-bit RGB array")
    write_bytes_atomic(path, data.tobytes())
