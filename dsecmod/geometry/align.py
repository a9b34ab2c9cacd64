"""Bring RGB frames and events into one event-camera frame: the rectified one (camRect0) or the distorted sensor
frame (cam0), where DSEC-Detection's labels live.

Pixel coordinates follow OpenCV: integer coordinates are pixel centres, in `rectify_map.h5`, in the homography and in
`cv2.remap` alike, so no half-pixel shifts appear anywhere. All per-pixel work is precomputed once per calibration:
`RgbAligner` holds the remap tables, `EventRectifier` a lookup table of target pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np

from dsecmod.dsec.calibration import Calibration
from dsecmod.dsec.rectify import RectifyMap
from dsecmod.events.record import Events
from dsecmod.geometry.homography import apply_homography, rgb_to_event_homography
from dsecmod.geometry.targets import AUTO_INTERPOLATION, TARGETS, Interpolation, Target
from dsecmod.jit import njit

INTERPOLATIONS: dict[Interpolation, int] = {"linear": cv2.INTER_LINEAR, "cubic": cv2.INTER_CUBIC}


@dataclass(frozen=True, eq=False)
class RgbAligner:
    """Warps rectified RGB frames (camRect1) into an event-camera frame with one precomputed `cv2.remap`.

    map_x, map_y (event-frame shape, float32): the RGB pixel each output pixel samples. For "rectified" that is
    H⁻¹ of the output pixel; for "distorted", H⁻¹ of where the sensor pixel lands in camRect0 (`rectify_map`).
    The rectified target is a pure homography and is warped with `cv2.warpPerspective`; the distorted one uses the
    maps in OpenCV's fixed-point form (`cv2.convertMaps`): faster than float maps, and with
    "cubic" it reproduces DSEC-Detection's published distorted frames almost bit for bit (their
    `remap_images_to_events.py` uses INTER_CUBIC). eq=False: ndarray fields have no truth value.
    """

    target: Target
    homography: np.ndarray
    map_x: np.ndarray
    map_y: np.ndarray
    rgb_size: tuple[int, int]
    interpolation: Interpolation = "cubic"
    _fixed_maps: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        _check_target(self.target)
        if self.interpolation not in INTERPOLATIONS:
            raise ValueError(f"interpolation is {self.interpolation!r}, expected one of {list(INTERPOLATIONS)}")
        if self.map_x.shape != self.map_y.shape or self.map_x.ndim != 2:
            raise ValueError(f"map_x {self.map_x.shape} and map_y {self.map_y.shape} must be one (H, W) shape")
        object.__setattr__(self, "map_x", np.ascontiguousarray(self.map_x, dtype=np.float32))
        object.__setattr__(self, "map_y", np.ascontiguousarray(self.map_y, dtype=np.float32))
        object.__setattr__(self, "_fixed_maps", cv2.convertMaps(self.map_x, self.map_y, cv2.CV_16SC2))

    @classmethod
    def create(
        cls,
        calib: Calibration,
        target: Target = "rectified",
        rectify_map: RectifyMap | None = None,
        interpolation: Interpolation | Literal["auto"] = "auto",
    ) -> RgbAligner:
        """The aligner for one calibration; for "distorted" the map is rebuilt from `calib` when not given.
        `interpolation` "auto" takes the target's reference (`AUTO_INTERPOLATION`)."""
        _check_target(target)
        if interpolation == "auto":
            interpolation = AUTO_INTERPOLATION[target]
        H = rgb_to_event_homography(calib)
        if target == "rectified":
            w, h = calib.cameras["camRect0"].resolution
            x_event, y_event = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        else:
            if rectify_map is None:
                rectify_map = RectifyMap.from_calibration(calib)
            sensor = calib.cameras["cam0"].resolution
            if (rectify_map.width, rectify_map.height) != sensor:
                raise ValueError(
                    f"rectify map is {rectify_map.width}x{rectify_map.height}, cam0 is {sensor[0]}x{sensor[1]}"
                )
            x_event = rectify_map.xy[..., 0].astype(np.float64)
            y_event = rectify_map.xy[..., 1].astype(np.float64)
        map_x, map_y = apply_homography(np.linalg.inv(H), x_event, y_event)
        return cls(target, H, map_x, map_y, calib.cameras["camRect1"].resolution, interpolation)

    @property
    def size(self) -> tuple[int, int]:
        """Output (w, h)."""
        return self.map_x.shape[1], self.map_x.shape[0]

    def warp(self, rgb: np.ndarray) -> np.ndarray:
        """(h, w, 3) uint8 event-frame image from a rectified (1080, 1440, 3) uint8 frame; black outside it."""
        w, h = self.rgb_size
        if rgb.shape != (h, w, 3) or rgb.dtype != np.uint8:
            raise ValueError(f"expected a ({h}, {w}, 3) uint8 rectified RGB frame, got {rgb.shape} {rgb.dtype}")
        if self.target == "rectified":  # a pure homography: warpPerspective is the reference and 1.3x faster
            h_out, w_out = self.map_x.shape
            return cv2.warpPerspective(
                rgb,
                self.homography,
                (w_out, h_out),
                flags=INTERPOLATIONS[self.interpolation],
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=0,
            )
        fixed_xy, fixed_frac = self._fixed_maps
        return cv2.remap(
            rgb, fixed_xy, fixed_frac, INTERPOLATIONS[self.interpolation], borderMode=cv2.BORDER_CONSTANT, borderValue=0
        )


@dataclass(frozen=True, eq=False)
class EventRectifier:
    """Moves events into the target frame with one table lookup per event.

    For "rectified", lut[y * W + x] is the flat index `y_r * W + x_r` of the rectified pixel nearest to where sensor
    pixel (x, y) lands (`rectify_map` rounded with `np.round`), or -1 when it lands outside [0, W) x [0, H).
    For "distorted", events already are in the target frame and lut is None.
    """

    target: Target
    width: int
    height: int
    lut: np.ndarray | None

    @classmethod
    def create(cls, rectify_map: RectifyMap | None, target: Target = "rectified") -> EventRectifier:
        _check_target(target)
        if target == "distorted":
            return cls(target, 0, 0, None)
        if rectify_map is None:
            raise ValueError("the rectified target needs a rectify map")
        w, h = rectify_map.width, rectify_map.height
        x_rect = np.round(rectify_map.xy[..., 0]).ravel()
        y_rect = np.round(rectify_map.xy[..., 1]).ravel()
        inside = (x_rect >= 0) & (x_rect < w) & (y_rect >= 0) & (y_rect < h)  # False for NaN as well
        lut = np.full(w * h, -1, dtype=np.int32)
        lut[inside] = y_rect[inside].astype(np.int32) * w + x_rect[inside].astype(np.int32)
        return cls(target, w, h, lut)

    def rectify(self, events: Events) -> tuple[Events, int]:
        """(events in the target frame, how many were dropped for landing outside it); p and t keep their order.

        One numba pass: lookup, filter and split into x, y at once (tests hold it to a plain numpy reference)."""
        if self.lut is None or len(events) == 0:
            return events, 0
        if int(events.x.max()) >= self.width or int(events.y.max()) >= self.height:
            raise ValueError(f"event coordinates exceed the {self.width}x{self.height} sensor")
        x, y, p, t, n = _rectify_kernel(events.x, events.y, events.p, events.t, self.lut, self.width)
        return Events(x=x[:n], y=y[:n], p=p[:n], t=t[:n]), len(events) - n


@njit()
def _rectify_kernel(
    x: np.ndarray, y: np.ndarray, p: np.ndarray, t: np.ndarray, lut: np.ndarray, width: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    n = x.shape[0]
    x_out = np.empty(n, np.uint16)
    y_out = np.empty(n, np.uint16)
    p_out = np.empty(n, np.uint8)
    t_out = np.empty(n, np.int64)
    k = 0
    for i in range(n):
        target = lut[np.int64(y[i]) * width + x[i]]
        if target >= 0:
            y_out[k] = target // width
            x_out[k] = target - (target // width) * width
            p_out[k] = p[i]
            t_out[k] = t[i]
            k += 1
    return x_out, y_out, p_out, t_out, k


def rectify_events(events: Events, rectify_map: RectifyMap | None, target: Target) -> tuple[Events, int]:
    """One-off `EventRectifier.create(rectify_map, target).rectify(events)`; keep an `EventRectifier` for streams:
    building its table (1-5 ms) costs as much as rectifying 100-300 k events."""
    return EventRectifier.create(rectify_map, target).rectify(events)


def _check_target(target: str) -> None:
    if target not in TARGETS:
        raise ValueError(f"target is {target!r}, expected one of {list(TARGETS)}")
