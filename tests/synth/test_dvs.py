"""The pixel model: numba kernel against its plain-numpy reference, and hand-checked crossings."""

from __future__ import annotations

import numpy as np
import pytest

from dsecmod.synth.dvs import PixelState, assemble_step, dvs_step, dvs_step_reference


def run_kernel(
    log0: np.ndarray, log1: np.ndarray, state: PixelState, refractory: float, t0: float = 0.0, t1: float = 2000.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cap = 64 * log0.size
    pix, t, p = np.empty(cap, np.int64), np.empty(cap), np.empty(cap, np.uint8)
    n = dvs_step(
        log0,
        log1,
        t0,
        t1,
        state.reference,
        state.last_event_us,
        state.threshold_on,
        state.threshold_off,
        refractory,
        pix,
        t,
        p,
    )
    assert n >= 0
    return pix[:n], t[:n], p[:n]


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("refractory", [0.0, 150.0])
def test_kernel_matches_reference(seed: int, refractory: float) -> None:
    rng = np.random.default_rng(seed)
    log0 = rng.normal(0, 1, 5000).astype(np.float32)
    a = PixelState.create(log0, 0.2, 0.03, np.random.default_rng(seed))
    b = PixelState.create(log0, 0.2, 0.03, np.random.default_rng(seed))
    prev = log0
    for step in range(4):
        cur = (prev + rng.normal(0, 0.4, prev.size)).astype(np.float32)
        ka = run_kernel(prev, cur, a, refractory, step * 2000.0, (step + 1) * 2000.0)
        kb = dvs_step_reference(prev, cur, step * 2000.0, (step + 1) * 2000.0, b, refractory)
        np.testing.assert_array_equal(ka[0], kb[0])
        np.testing.assert_allclose(ka[1], kb[1], rtol=0, atol=1e-6)
        np.testing.assert_array_equal(ka[2], kb[2])
        np.testing.assert_array_equal(a.reference, b.reference)
        prev = cur


def test_crossings_by_hand() -> None:
    # one pixel, threshold 0.25, log intensity rises linearly by 1.0 over [0, 1000] us: 4 ON events at 250, 500, 750,
    # 1000 us; a second pixel falls by 0.6: 2 OFF events at 1000*0.25/0.6 and 1000*0.5/0.6
    state = PixelState(
        reference=np.zeros(2, np.float32),
        last_event_us=np.full(2, -1e18),
        threshold_on=np.full(2, 0.25, np.float32),
        threshold_off=np.full(2, 0.25, np.float32),
    )
    pix, t, p = run_kernel(np.zeros(2, np.float32), np.array([1.0, -0.6], np.float32), state, 0.0, 0.0, 1000.0)
    np.testing.assert_array_equal(pix, [0, 0, 0, 0, 1, 1])
    np.testing.assert_allclose(t, [250, 500, 750, 1000, 1000 * 0.25 / 0.6, 1000 * 0.5 / 0.6], atol=1e-3)
    np.testing.assert_array_equal(p, [1, 1, 1, 1, 0, 0])
    np.testing.assert_allclose(state.reference, [1.0, -0.5], atol=1e-6)


def test_refractory_period_swallows_events() -> None:
    state = PixelState(
        reference=np.zeros(1, np.float32),
        last_event_us=np.full(1, -1e18),
        threshold_on=np.full(1, 0.1, np.float32),
        threshold_off=np.full(1, 0.1, np.float32),
    )
    # a rise of 1.05 over 1000 us crosses 10 thresholds of 0.1; with 250 us refractory only the crossings at
    # levels 0.1, 0.4, 0.7 and 1.0 fire
    _, t, _ = run_kernel(np.zeros(1, np.float32), np.full(1, 1.05, np.float32), state, 250.0, 0.0, 1000.0)
    np.testing.assert_allclose(t, np.array([0.1, 0.4, 0.7, 1.0]) / 1.05 * 1000.0, atol=1e-2)
    assert state.reference[0] == pytest.approx(1.0, abs=1e-5)  # the reference still followed the signal


def test_assemble_step_sorts_by_time() -> None:
    rng = np.random.default_rng(1)
    n = 10_000
    pix = rng.integers(0, 640 * 480, n)
    t = rng.uniform(4000.0, 6000.0, n)
    p = rng.integers(0, 2, n).astype(np.uint8)
    x, y, pol, whole = assemble_step(pix, t, p, n, 4000.0, 640)
    order = np.argsort(np.floor(t), kind="stable")
    np.testing.assert_array_equal(whole, np.floor(t[order]).astype(np.int64))
    np.testing.assert_array_equal(x, pix[order] % 640)
    np.testing.assert_array_equal(y, pix[order] // 640)
    np.testing.assert_array_equal(pol, p[order])
