"""Textures: the night ground's pools of light are computed only where they reach, with the same bits as over the
whole street."""

from __future__ import annotations

import numpy as np
import pytest

from dsecmod.synth.textures import POOL_SIGMA_M, ground_texture


@pytest.mark.parametrize(("seed", "texel_m"), [(0, 0.05), (1, 0.2), (2, 0.5)])
def test_night_pools_equal_the_whole_street_formula(seed: int, texel_m: float) -> None:
    length_m, half_width_m = 300.0, 12.0
    night = ground_texture(np.random.default_rng(seed), length_m, half_width_m, texel_m, night=True)
    day = ground_texture(np.random.default_rng(seed), length_m, half_width_m, texel_m, night=False)
    assert np.array_equal(night.albedo, day.albedo)  # the pools only add light
    rows, cols = day.albedo.shape[:2]
    x = (np.arange(cols, dtype=np.float32) + 0.5) * texel_m - half_width_m
    z = (np.arange(rows, dtype=np.float32) + 0.5) * texel_m
    rng = np.random.default_rng(seed)  # replay the draws before the pools: the ground's noise and crosswalks
    ground_texture(rng, length_m, half_width_m, texel_m, night=False)
    expected = np.zeros_like(day.albedo)
    for side in (-6.0, 6.0):
        for zc in np.arange(rng.uniform(5, 30), length_m, 30.0):
            d2 = (x[None, :] - side) ** 2 + (z[:, None] - zc) ** 2
            pool = np.exp(-d2 / (2 * POOL_SIGMA_M**2)).astype(np.float32)
            expected += pool[..., None] * day.albedo * np.array([0.25, 0.2, 0.11], np.float32)
    assert expected.any() and expected.tobytes() == night.emissive.tobytes()
