"""egomotion/ego.py: the rotation and per-cell depths fitted to background flows, and the rotation's smoothing."""

from __future__ import annotations

import numpy as np

from dsecmod.egomotion import EgoMotion, fit_ego_motion, rotational_basis, smoothed_rotation


def test_ego_motion_fit_recovers_rotation_and_depths() -> None:
    rng = np.random.default_rng(1)
    focal, cx, cy = 569.0, 333.0, 222.0
    xy = np.stack([rng.uniform(0, 640, 60), rng.uniform(0, 480, 60)], axis=1)
    # a car translates along its heading: the foe is the principal point; it yaws, pitches a little and barely rolls
    omega, foe = np.array([0.01, -0.15, 0.0]), np.array([cx, cy])
    rho = rng.uniform(0.1, 2.0, 60)  # inverse times to contact: any depths
    flow = np.einsum("nij,j->ni", rotational_basis(xy[:, 0], xy[:, 1], focal, cx, cy), omega)
    flow += rho[:, None] * (xy - foe) + rng.normal(0, 3, (60, 2))
    flow[:6] = rng.uniform(-300, 300, (6, 2))  # a tenth are outliers (a moving object's cells)
    fitted_omega, fitted_rho = fit_ego_motion(xy, flow, np.ones(60), focal, cx, cy, foe, tilt_prior_cells=10.0)
    assert np.allclose(fitted_omega, omega, atol=0.01)  # 0.01 rad/s: 6 px/s of flow, under the flow floor
    assert np.median(np.abs(fitted_rho[6:] - rho[6:])) < 0.05


def test_rotational_basis_at_the_principal_point_is_pure_pitch_and_yaw() -> None:
    basis = rotational_basis(np.array([320.0]), np.array([240.0]), 500.0, 320.0, 240.0)[0]
    assert np.allclose(basis, [[0.0, -500.0, 0.0], [500.0, 0.0, 0.0]])


def test_smoothed_rotation_is_the_median_of_the_frames_around_and_zero_where_still() -> None:
    def ego(omega: tuple[float, float, float]) -> EgoMotion:
        return EgoMotion(np.array(omega), np.zeros((0, 2)), np.zeros(0), 0.0, 1.0)

    frames = [ego((0.0, 0.1, 0.0)), ego((0.0, 0.5, 0.0)), ego((0.0, 0.2, 0.0)), None, ego((0.0, 0.3, 0.0))]
    out = smoothed_rotation(frames, 1)
    assert np.allclose(out[:, 1], [0.3, 0.2, 0.35, 0.0, 0.3])
    assert np.allclose(smoothed_rotation(frames, 0)[:, 1], [0.1, 0.5, 0.2, 0.0, 0.3])
