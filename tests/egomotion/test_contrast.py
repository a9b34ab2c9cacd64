"""egomotion/contrast.py: the bilinear vote, the sharpness of a warp and the coarse-to-fine flow search."""

from __future__ import annotations

import numpy as np
import pytest

from dsecmod.egomotion import best_flow, sharpness, sum_of_squares, vote


def moving_texture(flow: tuple[float, float], seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Events of 60 texture points crossing a 64 px cell at `flow` px/s over 50 ms (pixel-rounded, as rectified)."""
    rng = np.random.default_rng(seed)
    points = rng.uniform(-100, 164, (60, 2))
    t = rng.uniform(-0.025, 0.025, 5000)
    k = rng.integers(0, 60, 5000)
    x, y = points[k, 0] + flow[0] * t, points[k, 1] + flow[1] * t
    inside = (x >= 0) & (x < 64) & (y >= 0) & (y < 64)
    return np.round(x[inside]), np.round(y[inside]), t[inside]


@pytest.mark.parametrize("flow", [(0.0, 0.0), (50.0, -20.0), (300.0, 100.0), (700.0, 400.0), (-900.0, 50.0)])
def test_contrast_maximisation_finds_the_flow(flow: tuple[float, float]) -> None:
    x, y, t = moving_texture(flow)
    ux, uy, coherence, nx, ny = best_flow(x, y, t, 0.0, 0.0, 64.0, 64.0, 0.0, 0.0, 1200.0, 0.05)
    # pixel-rounded events over 50 ms resolve about 20 px/s (one pixel over the window)
    assert abs(ux - flow[0]) <= 25 and abs(uy - flow[1]) <= 25
    assert 0.0 <= coherence <= 1.0 and abs(np.hypot(nx, ny) - 1) < 1e-6


def test_vote_spreads_one_event_bilinearly_inside_the_image_only() -> None:
    image = np.zeros((4, 5))
    vote(image, 1.25, 2.5)
    assert image.sum() == pytest.approx(1.0)
    assert image[2, 1] == pytest.approx(0.75 * 0.5) and image[3, 2] == pytest.approx(0.25 * 0.5)
    assert sum_of_squares(image) == pytest.approx(float(np.sum(image**2)))
    for gx, gy in [(-0.5, 1.0), (1.0, -0.1), (4.0, 1.0), (1.0, 3.0)]:  # the last row and column have no neighbour
        vote(image, gx, gy)
    assert image.sum() == pytest.approx(1.0)


def test_sharpness_is_largest_at_the_true_flow() -> None:
    x, y, t = moving_texture((300.0, 100.0), seed=3)
    image = np.zeros((100, 100))
    true = sharpness(x, y, t, 300.0, 100.0, -18.0, -18.0, 1.0, image)
    for ux, uy in [(0.0, 0.0), (260.0, 100.0), (300.0, 140.0), (-300.0, -100.0)]:
        assert sharpness(x, y, t, ux, uy, -18.0, -18.0, 1.0, image) < true
