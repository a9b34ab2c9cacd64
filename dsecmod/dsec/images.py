"""DSEC's rectified RGB frames: 8-bit PNG, read and written with OpenCV, RGB channel order in memory."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from dsecmod.errors import DsecmodError
from dsecmod.files import write_bytes_atomic


def read_bgr(path: str | Path) -> np.ndarray:
    """A BGR uint8 (H, W, 3) image (OpenCV's order) from a PNG or JPEG file; for pipelines that never show it."""
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise DsecmodError("image is missing or cannot be decoded", path, "check the file, or unzip the images again")
    return bgr


def read_rgb(path: str | Path) -> np.ndarray:
    """An RGB uint8 (H, W, 3) image from a PNG or JPEG file."""
    return cv2.cvtColor(read_bgr(path), cv2.COLOR_BGR2RGB)


# zlib level 1, Huffman coding only, the UP filter: 1.2x faster than OpenCV 5's default (itself 1.7x faster than
# an explicit level 1) for 3 % more bytes on a real DSEC frame, and smaller files on 640x480 ones (bench_png.py)
PNG_PARAMS = [cv2.IMWRITE_PNG_COMPRESSION, 1, cv2.IMWRITE_PNG_STRATEGY, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY,
              cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_UP]


def write_bgr_png(path: str | Path, bgr: np.ndarray) -> None:
    """Write a BGR uint8 image (OpenCV's order) as PNG with `PNG_PARAMS`, atomically."""
    ok, data = cv2.imencode(".png", bgr, PNG_PARAMS)
    if not ok:
        raise DsecmodError("image could not be encoded", path, "pass an 8-bit 3-channel array")
    write_bytes_atomic(path, data.tobytes())


def write_rgb_png(path: str | Path, rgb: np.ndarray) -> None:
    """Write an RGB uint8 image as PNG with `PNG_PARAMS`, atomically."""
    write_bgr_png(path, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
