"""egomotion/road.py: the speed-to-height ratio and pitch correction that sharpen the road, and k over frames."""

from __future__ import annotations

import numpy as np
import pytest

from dsecmod.egomotion import EgoMotion, best_ground_motion, rotational_basis, speed_per_height


@pytest.mark.parametrize(("k", "pitch_error"), [(0.0, 0.0), (2.5, 0.04), (7.0, -0.06), (12.0, 0.02)])
def test_ground_motion_is_the_k_and_pitch_that_sharpen_the_road(k: float, pitch_error: float) -> None:
    """Texture points on a flat road, seen from a camera driving at k = speed / height, yawing and pitching, with
    the pitch rate given off by `pitch_error`: the search finds k (to 3 %, or 0.2 /s) and the pitch correction (to
    5 mrad/s where the road moves), and gains sharpness over no motion when the road moves."""
    rng = np.random.default_rng(2)
    focal, cx, cy = 560.0, 320.0, 240.0
    points = np.stack([rng.uniform(0, 640, 400), rng.uniform(cy + 35, 480, 400)], axis=1)
    omega = np.array([0.03, 0.05, 0.0])
    t = rng.uniform(-0.025, 0.025, 30000)
    which = rng.integers(0, 400, 30000)
    start = points[which]
    flow = np.einsum("nij,j->ni", rotational_basis(start[:, 0], start[:, 1], focal, cx, cy), omega)
    flow += (k * (start[:, 1] - cy) / focal)[:, None] * (start - [cx, cy])
    xy = start + flow * t[:, None]
    keep = (xy[:, 0] >= 0) & (xy[:, 0] < 640) & (xy[:, 1] > cy + 30) & (xy[:, 1] < 480)
    x, y, t = xy[keep, 0], xy[keep, 1], t[keep]
    basis = rotational_basis(x, y, focal, cx, cy)
    rotation = basis @ (omega - [pitch_error, 0.0, 0.0])
    found, correction, gain = best_ground_motion(
        x,
        y,
        t,
        rotation[:, 0].copy(),
        rotation[:, 1].copy(),
        basis[:, 0, 0].copy(),
        basis[:, 1, 0].copy(),
        cy,
        focal,
        cx,
        cy,
        20.0,
        0.1,
    )
    assert abs(found - k) <= max(0.03 * k, 0.2)
    assert abs(correction - pitch_error) <= 0.005
    assert gain >= 1.0 and (k == 0.0 or gain > 1.2)


def test_speed_per_height_counts_sharpening_frames_only_and_interpolates() -> None:
    def ego(k: float, gain: float) -> EgoMotion:
        return EgoMotion(np.zeros(3), np.zeros((0, 2)), np.zeros(0), k, gain)

    frames = [ego(2.0, 1.5), ego(9.0, 1.1), ego(4.0, 1.3), None, ego(float("nan"), float("nan"))]
    k = speed_per_height(frames, min_gain=1.2, frames=1)
    # frame 1 does not count (gain 1.1): its neighbours' median; frame 3 is still: 0; frame 4 has no counting
    # neighbour within 1 frame: interpolated (beyond the last known frame: that frame's value)
    assert np.allclose(k, [2.0, 3.0, 4.0, 0.0, 0.0])
    assert np.allclose(speed_per_height(frames, min_gain=1.2, frames=5), [3.0, 3.0, 3.0, 0.0, 3.0])
    assert np.isnan(speed_per_height([ego(1.0, 1.0)], min_gain=1.2, frames=5)).all()
