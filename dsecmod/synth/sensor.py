"""The RGB camera's sensor: exposure, shot and read noise, gain, gamma and 8-bit quantisation.

`expose` is the numba kernel (one pass over the 1440x1080x3 frame); `expose_reference` is the same model in
plain numpy, for the test that they agree.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dsecmod.jit import njit

GAMMA = 1 / 2.2
LUT_SIZE = 4096
GAMMA_LUT = np.round(np.linspace(0.0, 1.0, LUT_SIZE) ** GAMMA * 255.0).astype(np.uint8)


@njit(fastmath=True)
def expose(
    radiance: np.ndarray,
    signal_scale: float,
    full_well: float,
    read_noise: float,
    gain: float,
    shot: np.ndarray,
    read: np.ndarray,
    lut: np.ndarray,
) -> np.ndarray:
    """8-bit image from linear radiance: electrons = min(radiance * signal_scale, 1) * full_well, plus
    sqrt(electrons) * shot + read_noise * read (standard normal fields), times gain / full_well, clipped, gamma."""
    h, w, c = radiance.shape
    out = np.empty((h, w, c), np.uint8)
    top = lut.shape[0] - 1
    for y in range(h):
        for x in range(w):
            for k in range(c):
                e = radiance[y, x, k] * signal_scale
                if e > 1.0:
                    e = 1.0
                e *= full_well
                v = (e + np.sqrt(e) * shot[y, x, k] + read_noise * read[y, x, k]) * (gain / full_well)
                if v < 0.0:
                    v = 0.0
                elif v > 1.0:
                    v = 1.0
                out[y, x, k] = lut[int(v * top + 0.5)]
    return out


def expose_reference(
    radiance: np.ndarray,
    signal_scale: float,
    full_well: float,
    read_noise: float,
    gain: float,
    shot: NDArray[np.float32],
    read: NDArray[np.float32],
    lut: NDArray[np.uint8],
) -> NDArray[np.uint8]:
    """`expose` in plain numpy (float64): the 8-bit frame of `radiance` through exposure, shot and read noise, gain and
    the gamma LUT, for the test that the numba kernel agrees."""
    e = np.minimum(radiance.astype(np.float64) * signal_scale, 1.0) * full_well
    v = np.clip((e + np.sqrt(e) * shot + read_noise * read) * (gain / full_well), 0.0, 1.0)
    return lut[(v * (len(lut) - 1) + 0.5).astype(np.int64)]
