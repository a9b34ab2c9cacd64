"""Event-camera pixel model on log intensity (the DVS principle, as ESIM and v2e implement it).

Each pixel keeps a reference log intensity. Between two rendered samples the log intensity is taken as linear in
time; every crossing of the pixel's ON or OFF contrast threshold above or below the reference emits an event at the
interpolated (sub-millisecond) time and moves the reference by one threshold. A crossing within the refractory
period after the pixel's previous event is swallowed (the reference still moves). Thresholds differ from pixel to
pixel. Noise (background activity, hot pixels) is added by `NoiseModel` in the generator.

`dvs_step` is the numba kernel; `dvs_step_reference` is the same model in plain numpy, for the test that they agree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dsecmod.jit import njit


@dataclass
class PixelState:
    """Per-pixel state of the sensor, flat arrays over H*W pixels."""

    reference: np.ndarray  # float32 log intensity at the last reset
    last_event_us: np.ndarray  # float64 time of the last emitted event
    threshold_on: np.ndarray  # float32 positive contrast threshold
    threshold_off: np.ndarray  # float32 positive contrast threshold (for decreases)

    @classmethod
    def create(cls, log_intensity: np.ndarray, contrast: float, spread: float, rng: np.random.Generator) -> PixelState:
        n = log_intensity.size
        floor = 0.25 * contrast
        on = np.maximum(rng.normal(contrast, spread, n), floor).astype(np.float32)
        off = np.maximum(rng.normal(contrast, spread, n), floor).astype(np.float32)
        return cls(
            reference=log_intensity.ravel().astype(np.float32).copy(),
            last_event_us=np.full(n, -1e18),
            threshold_on=on,
            threshold_off=off,
        )


@njit()
def dvs_step(
    log0: np.ndarray,
    log1: np.ndarray,
    t0: float,
    t1: float,
    reference: np.ndarray,
    last_event: np.ndarray,
    threshold_on: np.ndarray,
    threshold_off: np.ndarray,
    refractory_us: float,
    out_pixel: np.ndarray,
    out_t: np.ndarray,
    out_p: np.ndarray,
) -> int:
    """Events of all pixels between samples log0 (at t0) and log1 (at t1), in pixel order.

    Writes pixel index, time (float us) and polarity into the out_* arrays and returns the count, or -1 when they
    are too small (the state is then unchanged for no pixel beyond the one that overflowed: call again with larger
    buffers only after restoring state -- the generator sizes buffers so this does not happen).
    """
    n = 0
    capacity = out_t.shape[0]
    dt = t1 - t0
    for i in range(log1.shape[0]):
        a = log0[i]
        b = log1[i]
        ref = reference[i]
        if b - ref >= threshold_on[i]:
            c = threshold_on[i]
            polarity = 1
            step = c
        elif ref - b >= threshold_off[i]:
            c = threshold_off[i]
            polarity = 0
            step = -c
        else:
            continue
        slope = b - a
        last = last_event[i]
        while (b - (ref + step)) * step >= 0.0:
            ref += step
            if slope != 0.0:
                frac = (ref - a) / slope
                if frac < 0.0:
                    frac = 0.0
                elif frac > 1.0:
                    frac = 1.0
            else:
                frac = 1.0
            t = t0 + frac * dt
            if t - last >= refractory_us:
                if n >= capacity:
                    return -1
                out_pixel[n] = i
                out_t[n] = t
                out_p[n] = polarity
                n += 1
                last = t
        reference[i] = ref
        last_event[i] = last
    return n


def dvs_step_reference(
    log0: np.ndarray,
    log1: np.ndarray,
    t0: float,
    t1: float,
    state: PixelState,
    refractory_us: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plain-numpy version of `dvs_step` (vectorised over pixels, looping over crossings); returns events in
    pixel-then-time order and updates `state` the same way."""
    ref = state.reference.astype(np.float32)
    diff_on = log1 - ref
    on = diff_on >= state.threshold_on
    off = ~on & ((ref - log1) >= state.threshold_off)
    step = np.where(on, state.threshold_on, np.where(off, -state.threshold_off, np.float32(0))).astype(np.float32)
    active = np.flatnonzero(on | off)
    a, b = log0[active], log1[active]
    r, s = ref[active], step[active]
    last = state.last_event_us[active].copy()
    slope = b - a
    pixels, times, polarities = [], [], []
    going = np.ones(active.size, bool)
    while True:
        nxt = (r + s).astype(np.float32)
        going &= (b - nxt) * s >= 0
        if not going.any():
            break
        r = np.where(going, nxt, r).astype(np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(slope != 0, np.clip((r - a) / np.where(slope != 0, slope, 1), 0.0, 1.0), 1.0)
        t = t0 + frac.astype(np.float64) * (t1 - t0)
        emit = going & (t - last >= refractory_us)
        pixels.append(active[emit])
        times.append(t[emit])
        polarities.append(np.where(s[emit] > 0, 1, 0).astype(np.uint8))
        last = np.where(emit, t, last)
    state.reference[active] = r
    state.last_event_us[active] = last
    if not pixels:
        return np.empty(0, np.int64), np.empty(0), np.empty(0, np.uint8)
    pix = np.concatenate(pixels)
    order = np.lexsort((np.concatenate(times), pix))
    return pix[order], np.concatenate(times)[order], np.concatenate(polarities)[order]


@njit()
def assemble_step(
    pixel: np.ndarray, t: np.ndarray, p: np.ndarray, n: int, t0: float, width: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The first n events of one step as DSEC columns (x, y, p, integer t), in time order: a counting sort on
    whole microseconds since t0 (stable, O(n)); times are >= 0, so truncation is floor."""
    base = int(t0)
    span = int(t[:n].max()) - base + 1 if n else 1
    counts = np.zeros(span + 1, np.int64)
    for i in range(n):
        counts[int(t[i]) - base + 1] += 1
    for k in range(1, span + 1):
        counts[k] += counts[k - 1]
    x_out = np.empty(n, np.uint16)
    y_out = np.empty(n, np.uint16)
    p_out = np.empty(n, np.uint8)
    t_out = np.empty(n, np.int64)
    for i in range(n):
        whole = int(t[i])
        j = counts[whole - base]
        counts[whole - base] += 1
        x_out[j] = pixel[i] % width
        y_out[j] = pixel[i] // width
        p_out[j] = p[i]
        t_out[j] = whole
    return x_out, y_out, p_out, t_out
