"""Dense tensors from events: polarity histogram, voxel grid, time surface, RENet-style event image.

Every function takes events whose x, y are already integer pixel coordinates inside a height x width frame (the
caller rectifies and drops out-of-image events first; an event outside the frame raises ValueError rather than
writing out of bounds) and returns a (C, H, W) array. Polarity p: 0 = OFF, anything else = ON; wherever a
representation has a channel per polarity, channel 0 is OFF and channel 1 is ON.

The hot loops are serial numba kernels; each has a plain-numpy `*_reference` beside it for the test that they agree
bit for bit. `REPRESENTATIONS` holds each representation as a frozen dataclass of its parameters that declares its
channels, dtype, how review draws it and whether it is event counts (what check, augmentation and the models take);
`representation(name, **params)` builds one from a configuration, `represent` applies one.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, ClassVar, Literal

import numpy as np

from dsecmod.errors import DsecmodError
from dsecmod.jit import njit
from dsecmod.registry import Registry

NO_EVENT = np.iinfo(np.int64).min
"""Last-event time of a pixel that has none (time surface)."""


def _check_lengths(*columns: np.ndarray) -> None:
    """ValueError when the event columns differ in length (the kernels trust that they do not)."""
    if len({len(c) for c in columns}) > 1:
        raise ValueError(f"event arrays differ in length: {[len(c) for c in columns]}")


def _check_frame(x: np.ndarray, y: np.ndarray, height: int, width: int) -> None:
    """ValueError when an event lies outside the frame: the references' version of the kernels' check."""
    if len(x) and (int(x.min()) < 0 or int(x.max()) >= width or int(y.min()) < 0 or int(y.max()) >= height):
        raise ValueError(f"event outside the {width}x{height} frame")


# --- polarity histogram -------------------------------------------------------------------------------------------


@njit()
def _polarity_histogram_kernel(x: np.ndarray, y: np.ndarray, p: np.ndarray, height: int, width: int) -> np.ndarray:
    """Flat (2*H*W) uint8 saturating counts; one pass, a branch instead of a wider counter and a final clip."""
    plane = height * width
    out = np.zeros(2 * plane, np.uint8)
    for i in range(x.shape[0]):
        xi = np.intp(x[i])
        yi = np.intp(y[i])
        if xi < 0 or xi >= width or yi < 0 or yi >= height:
            raise ValueError("event outside the frame")
        k = yi * width + xi
        if p[i] != 0:
            k += plane
        v = out[k]
        if v != 255:
            out[k] = v + 1
    return out


def polarity_histogram(x: np.ndarray, y: np.ndarray, p: np.ndarray, height: int = 480, width: int = 640) -> np.ndarray:
    """Event counts per pixel and polarity, uint8 (2, H, W), channel 0 OFF and 1 ON, saturating at 255."""
    _check_lengths(x, y, p)
    return _polarity_histogram_kernel(x, y, p, height, width).reshape(2, height, width)


@njit()
def _mapped_polarity_histogram_kernel(
    x: np.ndarray, y: np.ndarray, p: np.ndarray, pixel_map: np.ndarray, sensor_width: int, plane: int
) -> np.ndarray:
    out = np.zeros(2 * plane, np.uint8)
    for i in range(x.shape[0]):
        k = pixel_map[np.intp(y[i]) * sensor_width + np.intp(x[i])]
        if k < 0:
            continue
        if p[i] != 0:
            k += plane
        v = out[k]
        if v != 255:
            out[k] = v + 1
    return out


def mapped_polarity_histogram(
    x: np.ndarray,
    y: np.ndarray,
    p: np.ndarray,
    pixel_map: np.ndarray,
    sensor_width: int = 640,
    height: int = 480,
    width: int = 640,
) -> np.ndarray:
    """`polarity_histogram` of sensor events moved through `pixel_map` (flat target index per flat sensor pixel,
    -1 = dropped; `EventRectifier.lut`) in the same pass: equal to rectifying first, without the rectified copy."""
    _check_lengths(x, y, p)
    if len(x) and (int(x.max()) >= sensor_width or (int(y.max()) + 1) * sensor_width > len(pixel_map)):
        raise ValueError(f"event outside the {sensor_width}x{len(pixel_map) // sensor_width} sensor")
    return _mapped_polarity_histogram_kernel(x, y, p, pixel_map, sensor_width, height * width).reshape(2, height, width)


def polarity_histogram_reference(
    x: np.ndarray, y: np.ndarray, p: np.ndarray, height: int = 480, width: int = 640
) -> np.ndarray:
    """Plain-numpy `polarity_histogram`: np.bincount on a flat index, then clipped to 255."""
    _check_lengths(x, y, p)
    _check_frame(x, y, height, width)
    plane = height * width
    index = (p != 0).astype(np.intp) * plane + y.astype(np.intp) * width + x.astype(np.intp)
    counts = np.bincount(index, minlength=2 * plane)
    return np.minimum(counts, 255).astype(np.uint8).reshape(2, height, width)


# --- voxel grid ---------------------------------------------------------------------------------------------------


def _check_window(t0_us: int, t1_us: int, bins: int) -> None:
    if t1_us <= t0_us:
        raise ValueError(f"empty time window [{t0_us}, {t1_us})")
    if bins < 1:
        raise ValueError(f"bins must be at least 1, not {bins}")


@njit()
def _voxel_grid_kernel(
    x: np.ndarray, y: np.ndarray, p: np.ndarray, t: np.ndarray, t0: int, t1: int, bins: int, height: int, width: int
) -> np.ndarray:
    """Flat (bins*H*W) float32 voxel grid: weights in float64, accumulated in float32 in event order, left bin
    before right bin (the order the reference reproduces, so the two agree exactly)."""
    plane = height * width
    out = np.zeros(bins * plane, np.float32)
    scale = float(bins - 1)
    span = float(t1 - t0)
    for i in range(x.shape[0]):
        ti = t[i]
        if ti < t0 or ti >= t1:
            continue
        xi = np.intp(x[i])
        yi = np.intp(y[i])
        if xi < 0 or xi >= width or yi < 0 or yi >= height:
            raise ValueError("event outside the frame")
        tn = scale * float(ti - t0) / span
        left = np.intp(tn)  # tn >= 0: truncation is floor
        frac = tn - left
        polarity = 1.0 if p[i] != 0 else -1.0
        k = left * plane + yi * width + xi
        out[k] += np.float32(polarity * (1.0 - frac))
        if left + 1 < bins:
            out[k + plane] += np.float32(polarity * frac)
    return out


def voxel_grid(
    x: np.ndarray,
    y: np.ndarray,
    p: np.ndarray,
    t: np.ndarray,
    t0_us: int,
    t1_us: int,
    bins: int,
    height: int,
    width: int,
) -> np.ndarray:
    """Voxel grid (Zhu et al. / E2VID), float32 (bins, H, W): each event in [t0, t1) adds +1 (ON) or -1 (OFF),
    split linearly between the two bins nearest tn = (bins - 1) * (t - t0) / (t1 - t0); others add nothing."""
    _check_lengths(x, y, p, t)
    _check_window(t0_us, t1_us, bins)
    return _voxel_grid_kernel(x, y, p, t, t0_us, t1_us, bins, height, width).reshape(bins, height, width)


def voxel_grid_reference(
    x: np.ndarray,
    y: np.ndarray,
    p: np.ndarray,
    t: np.ndarray,
    t0_us: int,
    t1_us: int,
    bins: int,
    height: int,
    width: int,
) -> np.ndarray:
    """Plain-numpy `voxel_grid`: np.add.at over the interleaved (left, right) contributions, which is the kernel's
    float32 accumulation order, so the result is bit-exact."""
    _check_lengths(x, y, p, t)
    _check_window(t0_us, t1_us, bins)
    inside = (t >= t0_us) & (t < t1_us)
    x, y, p, t = x[inside], y[inside], p[inside], t[inside]
    _check_frame(x, y, height, width)
    plane = height * width
    tn = (bins - 1) * (t - t0_us).astype(np.float64) / float(t1_us - t0_us)
    left = tn.astype(np.intp)
    frac = tn - left
    polarity = np.where(p != 0, 1.0, -1.0)
    pixel = y.astype(np.intp) * width + x.astype(np.intp)
    index = np.stack([left * plane + pixel, (left + 1) * plane + pixel], axis=1)
    weight = np.stack([polarity * (1.0 - frac), polarity * frac], axis=1).astype(np.float32)
    keep = np.stack([np.ones(len(left), bool), left + 1 < bins], axis=1)
    out = np.zeros(bins * plane, np.float32)
    np.add.at(out, index[keep], weight[keep])
    return out.reshape(bins, height, width)


# --- time surface -------------------------------------------------------------------------------------------------


@njit()
def _last_event_kernel(
    x: np.ndarray, y: np.ndarray, p: np.ndarray, t: np.ndarray, t_ref: int, height: int, width: int
) -> np.ndarray:
    """Flat (2*H*W) int64 time of the latest event with t <= t_ref per pixel and polarity, NO_EVENT where none.
    A running maximum, so the order of the events does not matter."""
    plane = height * width
    out = np.full(2 * plane, NO_EVENT, np.int64)
    for i in range(x.shape[0]):
        ti = t[i]
        if ti > t_ref:
            continue
        xi = np.intp(x[i])
        yi = np.intp(y[i])
        if xi < 0 or xi >= width or yi < 0 or yi >= height:
            raise ValueError("event outside the frame")
        k = yi * width + xi
        if p[i] != 0:
            k += plane
        if ti > out[k]:
            out[k] = ti
    return out


def _decay(last: np.ndarray, t_ref_us: int, tau_us: float) -> np.ndarray:
    """exp(-(t_ref - last) / tau) as float32, 0 where there is no event. Shared by kernel and reference, so the
    two agree exactly (numba's exp and numpy's may differ in the last bit)."""
    out = np.zeros(last.shape, np.float32)
    seen = last != NO_EVENT
    out[seen] = np.exp((last[seen] - t_ref_us) / float(tau_us))
    return out


def _check_tau(tau_us: float) -> None:
    if not tau_us > 0:
        raise ValueError(f"tau_us must be positive, not {tau_us}")


def time_surface(
    x: np.ndarray,
    y: np.ndarray,
    p: np.ndarray,
    t: np.ndarray,
    t_ref_us: int,
    tau_us: float,
    height: int,
    width: int,
) -> np.ndarray:
    """Time surface, float32 (2, H, W), channel 0 OFF and 1 ON: exp(-(t_ref - t_last) / tau) of the most recent
    event with t <= t_ref at each pixel, 0 where there is none."""
    _check_lengths(x, y, p, t)
    _check_tau(tau_us)
    last = _last_event_kernel(x, y, p, t, t_ref_us, height, width)
    return _decay(last, t_ref_us, tau_us).reshape(2, height, width)


def time_surface_reference(
    x: np.ndarray,
    y: np.ndarray,
    p: np.ndarray,
    t: np.ndarray,
    t_ref_us: int,
    tau_us: float,
    height: int,
    width: int,
) -> np.ndarray:
    """Plain-numpy `time_surface`: the latest event per pixel by np.maximum.at."""
    _check_lengths(x, y, p, t)
    _check_tau(tau_us)
    before = t <= t_ref_us
    x, y, p, t = x[before], y[before], p[before], t[before]
    _check_frame(x, y, height, width)
    plane = height * width
    index = (p != 0).astype(np.intp) * plane + y.astype(np.intp) * width + x.astype(np.intp)
    last = np.full(2 * plane, NO_EVENT, np.int64)
    np.maximum.at(last, index, t.astype(np.int64))
    return _decay(last, t_ref_us, tau_us).reshape(2, height, width)


# --- RENet-style event image --------------------------------------------------------------------------------------


def renet_image_from_counts(counts: np.ndarray, step: int = 128) -> np.ndarray:
    """RGB (3, H, W) uint8 from (2, H, W) OFF/ON counts: white paper, each ON event absorbs `step` of green and
    blue (red ink), each OFF event `step` of red and green (blue ink), each colour saturating at full."""
    off, on = np.minimum(counts.astype(np.uint16) * step, 255)
    image = np.empty((3, *counts.shape[1:]), np.uint8)
    image[0] = 255 - off
    image[1] = 255 - np.minimum(on + off, 255)
    image[2] = 255 - on
    return image


def renet_image(x: np.ndarray, y: np.ndarray, p: np.ndarray, height: int, width: int, step: int = 128) -> np.ndarray:
    """An 8-bit RGB event image, uint8 (3, H, W) with channels R, G, B, in the style of the RENet release's
    Event-images PNGs (white background, ON red, OFF blue).

    A reimplementation: the release never published its rule, and this is not it. The rule here: with n_on and
    n_off events at a pixel and ink(n) = min(n * step, 255), R = 255 - ink(n_off), G = 255 - min(ink(n_on) +
    ink(n_off), 255), B = 255 - ink(n_on). No event: white; ON only: towards red (255, 0, 0); OFF only: towards
    blue (0, 0, 255); both: darker. The default step 128 makes one event a light tint and two a full colour.
    """
    if not 1 <= step <= 255:
        raise ValueError(f"step must lie in 1..255, not {step}")
    return renet_image_from_counts(polarity_histogram(x, y, p, height, width), step)


# --- registry -----------------------------------------------------------------------------------------------------

Drawing = Literal["levels", "image", "polarity", "signed"]
"""How review draws a tensor: `levels` OFF/ON event counts as one-byte colour levels; `image` already RGB;
`polarity` OFF/ON intensities (channel 0, 1); `signed` the signed sum over channels, positive as ON."""


@dataclass(frozen=True)
class Representation:
    """An event representation a configuration can name. Its fields are its parameters (as tonic's transforms);
    its class declares what every later stage needs to know, so that a tensor is never told apart by its shape:

    - `dtype`, and `channels` (a property: it may depend on the parameters), of the (C, H, W) tensor;
    - `drawing`: how review draws it (`Drawing`);
    - `counts`: its channels are OFF/ON event counts, so summing them counts events (check's event rules) and
      augmentation can resample it (the count-preserving resampling of dsecmod.torch.augment, into the model's
      event levels), hence training and the models (which take `channels` per window) use it;
    - `maps_in_one_pass`: `through_map` computes it straight from sensor events through a rectification table
      (convert then skips rectifying first).
    Calling it on the events of [t0_us, t1_us) gives the tensor; `of_window` picks those events first."""

    name: ClassVar[str]
    dtype: ClassVar[type[np.generic]]
    drawing: ClassVar[Drawing]
    counts: ClassVar[bool] = False
    maps_in_one_pass: ClassVar[bool] = False

    @property
    def channels(self) -> int:
        raise NotImplementedError

    def __call__(
        self,
        x: np.ndarray,
        y: np.ndarray,
        p: np.ndarray,
        t: np.ndarray,
        t0_us: int,
        t1_us: int,
        height: int,
        width: int,
    ) -> np.ndarray:
        raise NotImplementedError

    def of_window(
        self,
        x: np.ndarray,
        y: np.ndarray,
        p: np.ndarray,
        t: np.ndarray,
        t0_us: int,
        t1_us: int,
        height: int,
        width: int,
    ) -> np.ndarray:
        """The tensor of the events in [t0_us, t1_us) (t non-decreasing, as in `Events`)."""
        _check_lengths(x, y, p, t)
        lo, hi = np.searchsorted(t, [t0_us, t1_us])
        window = slice(int(lo), int(hi))
        return self(x[window], y[window], p[window], t[window], t0_us, t1_us, height, width)

    def through_map(
        self,
        x: np.ndarray,
        y: np.ndarray,
        p: np.ndarray,
        pixel_map: np.ndarray,
        sensor_width: int,
        height: int,
        width: int,
    ) -> np.ndarray:
        """The tensor of sensor events moved through `pixel_map` (`EventRectifier.lut`) in one pass, equal to
        rectifying first; only where `maps_in_one_pass`."""
        raise NotImplementedError(f"{self.name} has no one-pass form")

    def params(self) -> dict[str, Any]:
        """The parameters, as a configuration's `representation_params` names them."""
        return asdict(self)

    @classmethod
    def require_counts(cls, use: str) -> None:
        """DsecmodError unless the tensors are event counts: `use` (e.g. "the event rules", plural) cannot
        take another kind."""
        if not cls.counts:
            known = ", ".join(n for n, r in REPRESENTATIONS.items() if r.counts)
            raise DsecmodError(
                f"{use} take event counts, and {cls.name} tensors are not",
                fix=f"convert with representation: {known} (the default)",
            )


@dataclass(frozen=True)
class PolarityHistogram(Representation):
    """Event counts per pixel and polarity, uint8 (2, H, W), channel 0 OFF and 1 ON, saturating at 255."""

    name: ClassVar[str] = "polarity_histogram"
    dtype: ClassVar[type[np.generic]] = np.uint8
    drawing: ClassVar[Drawing] = "levels"
    counts: ClassVar[bool] = True
    maps_in_one_pass: ClassVar[bool] = True

    @property
    def channels(self) -> int:
        return 2

    def __call__(
        self,
        x: np.ndarray,
        y: np.ndarray,
        p: np.ndarray,
        t: np.ndarray,
        t0_us: int,
        t1_us: int,
        height: int,
        width: int,
    ) -> np.ndarray:
        return polarity_histogram(x, y, p, height, width)

    def through_map(
        self,
        x: np.ndarray,
        y: np.ndarray,
        p: np.ndarray,
        pixel_map: np.ndarray,
        sensor_width: int,
        height: int,
        width: int,
    ) -> np.ndarray:
        return mapped_polarity_histogram(x, y, p, pixel_map, sensor_width, height, width)


@dataclass(frozen=True)
class VoxelGrid(Representation):
    """`voxel_grid`, float32 (bins, H, W)."""

    bins: int
    name: ClassVar[str] = "voxel_grid"
    dtype: ClassVar[type[np.generic]] = np.float32
    drawing: ClassVar[Drawing] = "signed"

    def __post_init__(self) -> None:
        if not isinstance(self.bins, int):
            raise TypeError(f"bins must be an integer, not {self.bins!r}")
        _check_window(0, 1, self.bins)

    @property
    def channels(self) -> int:
        return self.bins

    def __call__(
        self,
        x: np.ndarray,
        y: np.ndarray,
        p: np.ndarray,
        t: np.ndarray,
        t0_us: int,
        t1_us: int,
        height: int,
        width: int,
    ) -> np.ndarray:
        return voxel_grid(x, y, p, t, t0_us, t1_us, self.bins, height, width)


@dataclass(frozen=True)
class TimeSurface(Representation):
    """`time_surface` at the window end, float32 (2, H, W)."""

    tau_us: float
    name: ClassVar[str] = "time_surface"
    dtype: ClassVar[type[np.generic]] = np.float32
    drawing: ClassVar[Drawing] = "polarity"

    def __post_init__(self) -> None:
        _check_tau(self.tau_us)

    @property
    def channels(self) -> int:
        return 2

    def __call__(
        self,
        x: np.ndarray,
        y: np.ndarray,
        p: np.ndarray,
        t: np.ndarray,
        t0_us: int,
        t1_us: int,
        height: int,
        width: int,
    ) -> np.ndarray:
        return time_surface(x, y, p, t, t1_us, self.tau_us, height, width)


@dataclass(frozen=True)
class RenetImage(Representation):
    """`renet_image`, uint8 (3, H, W) RGB."""

    step: int = 128
    name: ClassVar[str] = "renet_image"
    dtype: ClassVar[type[np.generic]] = np.uint8
    drawing: ClassVar[Drawing] = "image"

    def __post_init__(self) -> None:
        if not isinstance(self.step, int):
            raise TypeError(f"step must be an integer, not {self.step!r}")
        if not 1 <= self.step <= 255:
            raise ValueError(f"step must lie in 1..255, not {self.step}")

    @property
    def channels(self) -> int:
        return 3

    def __call__(
        self,
        x: np.ndarray,
        y: np.ndarray,
        p: np.ndarray,
        t: np.ndarray,
        t0_us: int,
        t1_us: int,
        height: int,
        width: int,
    ) -> np.ndarray:
        return renet_image(x, y, p, height, width, self.step)


REPRESENTATIONS: Registry[type[Representation]] = Registry("representation")
"""Every representation by name; a new one is a `Representation` subclass registered here."""
for _rep in (PolarityHistogram, VoxelGrid, TimeSurface, RenetImage):  # each under the name it declares
    REPRESENTATIONS.register(_rep.name, _rep)


def representation_class(name: str) -> type[Representation]:
    """The representation called `name`; an unknown name is a DsecmodError listing the known ones."""
    return REPRESENTATIONS[name]


def representation(name: str, **params: Any) -> Representation:
    """The representation `name` with `params`; unknown names and parameters that do not fit are DsecmodErrors."""
    cls = representation_class(name)
    try:
        return cls(**params)
    except (TypeError, ValueError) as exc:
        raise DsecmodError(
            f"representation_params do not fit {name} ({exc})",
            fix=f"{name} takes {', '.join(f.name for f in fields(cls)) or 'no parameters'}",
        ) from None


def represent(
    name: str,
    x: np.ndarray,
    y: np.ndarray,
    p: np.ndarray,
    t: np.ndarray,
    t0_us: int,
    t1_us: int,
    height: int,
    width: int,
    **params: Any,
) -> np.ndarray:
    """The representation `name` of the events in [t0_us, t1_us) (t non-decreasing, as in `Events`)."""
    return representation(name, **params).of_window(x, y, p, t, t0_us, t1_us, height, width)
