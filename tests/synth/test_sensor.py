"""The RGB sensor kernel against its numpy reference."""

from __future__ import annotations

import numpy as np

from dsecmod.synth.sensor import GAMMA_LUT, expose, expose_reference


def test_expose_matches_reference() -> None:
    rng = np.random.default_rng(0)
    radiance = rng.uniform(0, 1.5, (40, 60, 3)).astype(np.float32)
    shot = rng.standard_normal((40, 60, 3)).astype(np.float32)
    read = rng.standard_normal((40, 60, 3)).astype(np.float32)
    a = expose(radiance, 0.9, 4000.0, 8.0, 2.0, shot, read, GAMMA_LUT)
    b = expose_reference(radiance, 0.9, 4000.0, 8.0, 2.0, shot, read, GAMMA_LUT)
    assert a.dtype == np.uint8
    assert np.abs(a.astype(int) - b.astype(int)).max() <= 1  # fastmath may round one LUT step differently
    assert np.mean(a != b) < 0.001


def test_more_gain_is_brighter_and_noisier() -> None:
    rng = np.random.default_rng(1)
    radiance = np.full((64, 64, 3), 0.05, np.float32)
    shot = rng.standard_normal((64, 64, 3)).astype(np.float32)
    read = rng.standard_normal((64, 64, 3)).astype(np.float32)
    dim = expose(radiance, 1.0, 4000.0, 8.0, 1.0, shot, read, GAMMA_LUT).astype(float)
    bright = expose(radiance, 1.0, 4000.0, 8.0, 4.0, shot, read, GAMMA_LUT).astype(float)
    assert bright.mean() > dim.mean() and bright.std() > dim.std()
