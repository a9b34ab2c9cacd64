"""Contrast maximisation (Gallego et al. 2018): the flow that makes a patch of events sharpest.

The events of a short window are warped along a candidate flow to the window's centre (t = 0) and voted bilinearly
into an image; the flow whose image has the largest sum of squares is the patch's flow. `best_flow` searches it
coarse to fine and says, from the sharp image's structure tensor, how much of it is an edge's normal flow only.
"""

from __future__ import annotations

import numpy as np

from dsecmod.jit import njit

COARSEST_GRID_PX = 16.0  # the flow search starts on a vote grid of this many pixels ...
FINEST_GRID_PX = 1.0  # ... halves it each level down to this ...
FLOW_LEVELS = 6  # ... over this many levels (grids of 16, 8, 4, 2, 1 px, then 1 px again at half the step)
LAST_LEVEL_STEP = 0.5  # the last level's step, in grid cells at the window's ends
WARP_MARGIN_PX = 16  # the vote image reaches this far beyond the patch and its warps
SEARCH_EPSILON = 1e-9  # steps per half range are rounded up, less this (an exact ratio is not one step more)


@njit(fastmath=True)
def vote(image: np.ndarray, gx: float, gy: float) -> None:  # pragma: no cover - compiled
    """One event's bilinear vote at grid position (gx, gy); none outside the image (nor on its last row or column,
    which have no neighbour to share it with)."""
    h, w = image.shape
    ix = int(np.floor(gx))
    iy = int(np.floor(gy))
    if ix < 0 or iy < 0 or ix >= w - 1 or iy >= h - 1:
        return
    fx = gx - ix
    fy = gy - iy
    image[iy, ix] += (1 - fx) * (1 - fy)
    image[iy, ix + 1] += fx * (1 - fy)
    image[iy + 1, ix] += (1 - fx) * fy
    image[iy + 1, ix + 1] += fx * fy


@njit(fastmath=True)
def sum_of_squares(image: np.ndarray) -> float:  # pragma: no cover - compiled
    """The contrast of a warped image: the sum of squares of its votes (the objective every search here maximises)."""
    total = 0.0
    for r in range(image.shape[0]):
        for c in range(image.shape[1]):
            total += image[r, c] * image[r, c]
    return total


@njit(fastmath=True)
def sharpness(
    x: np.ndarray,
    y: np.ndarray,
    t: np.ndarray,
    ux: float,
    uy: float,
    x0: float,
    y0: float,
    scale: float,
    image: np.ndarray,
) -> float:  # pragma: no cover - compiled
    """Sum of squares of the bilinear vote of events warped by flow (ux, uy) to t = 0, on a grid of `scale` px with
    its origin at (x0, y0); `image` is the (reused) vote image, overwritten."""
    image[:] = 0.0
    for i in range(x.shape[0]):
        gx = (x[i] - ux * t[i] - x0) / scale
        gy = (y[i] - uy * t[i] - y0) / scale
        vote(image, gx, gy)
    return sum_of_squares(image)


@njit(fastmath=True)
def best_flow(
    x: np.ndarray,
    y: np.ndarray,
    t: np.ndarray,
    x0: float,
    y0: float,
    width: float,
    height: float,
    centre_x: float,
    centre_y: float,
    half_range: float,
    span_s: float,
) -> tuple[float, float, float, float, float]:  # pragma: no cover - compiled
    """Contrast maximisation over flows within `half_range` px/s of the centre flow, for the events (x, y, t: s from
    the window's centre, `span_s` long) of the patch at (x0, y0) of `width` x `height` px; coarse to fine (grids of
    16, 8, 4, 2, 1 px): (ux, uy, coherence, nx, ny). Coherence (0-1) of the sharp image's structure tensor says how
    much of the flow is an edge's normal flow only (the aperture problem: 1 for one straight edge), (nx, ny) that
    normal."""
    margin = half_range * span_s / 2 + abs(centre_x) * span_s / 2 + abs(centre_y) * span_s / 2 + WARP_MARGIN_PX
    ox = x0 - margin
    oy = y0 - margin
    best_x = centre_x
    best_y = centre_y
    half = half_range
    image = np.zeros((1, 1))
    for level in range(FLOW_LEVELS):  # a step of one grid cell at the window's ends, the last level's half that
        scale = max(COARSEST_GRID_PX / 2**level, FINEST_GRID_PX)
        step = scale / span_s * (LAST_LEVEL_STEP if level == FLOW_LEVELS - 1 else 1.0)
        n = int(np.ceil(half / step - SEARCH_EPSILON))
        image = np.zeros((int((height + 2 * margin) / scale) + 2, int((width + 2 * margin) / scale) + 2))
        top = -1.0
        cx = best_x
        cy = best_y
        for a in range(-n, n + 1):
            for b in range(-n, n + 1):
                ux = cx + a * step
                uy = cy + b * step
                value = sharpness(x, y, t, ux, uy, ox, oy, scale, image)
                if value > top:
                    top = value
                    best_x = ux
                    best_y = uy
        half = step
    sharpness(x, y, t, best_x, best_y, ox, oy, FINEST_GRID_PX, image)
    jxx = jyy = jxy = 0.0
    h, w = image.shape
    for r in range(2, h - 2):  # gradients of the 3x3 box-blurred image
        for c in range(2, w - 2):
            gx = 0.0
            gy = 0.0
            for d in range(-1, 2):
                gx += image[r + d, c + 2] + image[r + d, c + 1] - image[r + d, c - 1] - image[r + d, c - 2]
                gy += image[r + 2, c + d] + image[r + 1, c + d] - image[r - 1, c + d] - image[r - 2, c + d]
            jxx += gx * gx
            jyy += gy * gy
            jxy += gx * gy
    trace = jxx + jyy
    if trace <= 0:
        return best_x, best_y, 0.0, 1.0, 0.0
    gap = np.sqrt((jxx - jyy) ** 2 + 4 * jxy * jxy)
    angle = 0.5 * np.arctan2(2 * jxy, jxx - jyy)  # the dominant gradient direction: the edge's normal
    return best_x, best_y, gap / trace, np.cos(angle), np.sin(angle)
