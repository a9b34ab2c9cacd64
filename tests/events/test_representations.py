"""Event representations: each numba kernel equals its numpy reference bit for bit, hand-computed small cases,
channel order, saturation, dtypes and shapes, and the registry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dsecmod.errors import DsecmodError
from dsecmod.events.representations import (
    REPRESENTATIONS,
    polarity_histogram,
    polarity_histogram_reference,
    renet_image,
    represent,
    representation,
    time_surface,
    time_surface_reference,
    voxel_grid,
    voxel_grid_reference,
)

H, W = 48, 64
T0 = 1_000_000
SPAN = 50_000

Columns = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _events(x: list[int], y: list[int], p: list[int], t: list[int]) -> Columns:
    return np.asarray(x, np.uint16), np.asarray(y, np.uint16), np.asarray(p, np.uint8), np.asarray(t, np.int64)


def _random(n: int, seed: int) -> Columns:
    """n time-sorted events on the H x W frame over [T0, T0 + SPAN), with one pixel hit 300 times."""
    rng = np.random.default_rng(seed)
    x = np.concatenate([rng.integers(0, W, n), np.full(300, 5)])
    y = np.concatenate([rng.integers(0, H, n), np.full(300, 7)])
    p = np.concatenate([rng.integers(0, 2, n), np.ones(300, int)])
    t = rng.integers(T0, T0 + SPAN, n + 300)
    order = np.argsort(t, kind="stable")
    return x[order].astype(np.uint16), y[order].astype(np.uint16), p[order].astype(np.uint8), t[order]


CORNERS = [(0, 0), (W - 1, 0), (0, H - 1), (W - 1, H - 1)]
CASES: dict[str, Columns] = {
    "empty": _events([], [], [], []),
    "single": _events([3], [4], [1], [T0 + 10]),
    "saturating": _events(
        [2] * 300 + [9] * 256, [1] * 300 + [8] * 256, [1] * 300 + [0] * 256, list(range(T0, T0 + 556))
    ),
    "corners": _events(
        [c[0] for c in CORNERS] * 2,
        [c[1] for c in CORNERS] * 2,
        [0] * 4 + [1] * 4,
        [T0, T0 + 1, SPAN // 2 + T0, T0 + SPAN - 1] * 2,
    ),
    "random": _random(20_000, seed=1),
}


# --- kernels equal their references -------------------------------------------------------------------------------


@pytest.mark.parametrize("case", CASES)
def test_polarity_histogram_equals_reference(case: str) -> None:
    x, y, p, _ = CASES[case]
    ours = polarity_histogram(x, y, p, H, W)
    np.testing.assert_array_equal(ours, polarity_histogram_reference(x, y, p, H, W))
    assert ours.dtype == np.uint8 and ours.shape == (2, H, W)


@pytest.mark.parametrize("bins", [1, 2, 5])
@pytest.mark.parametrize("case", CASES)
def test_voxel_grid_equals_reference_exactly(case: str, bins: int) -> None:
    """Exact, not approximately: both compute the float64 weights alike and add them in float32 in the same
    order."""
    x, y, p, t = CASES[case]
    t0, t1 = T0 + 5, T0 + SPAN - 100  # some events fall outside
    ours = voxel_grid(x, y, p, t, t0, t1, bins, H, W)
    np.testing.assert_array_equal(ours, voxel_grid_reference(x, y, p, t, t0, t1, bins, H, W))
    assert ours.dtype == np.float32 and ours.shape == (bins, H, W)


@pytest.mark.parametrize("t_ref", [T0 - 1, T0 + 10, T0 + SPAN // 2, T0 + SPAN])
@pytest.mark.parametrize("case", CASES)
def test_time_surface_equals_reference(case: str, t_ref: int) -> None:
    x, y, p, t = CASES[case]
    ours = time_surface(x, y, p, t, t_ref, 5_000, H, W)
    np.testing.assert_array_equal(ours, time_surface_reference(x, y, p, t, t_ref, 5_000, H, W))
    assert ours.dtype == np.float32 and ours.shape == (2, H, W)
    assert ((ours >= 0) & (ours <= 1)).all()


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 400),
    seed=st.integers(0, 2**32 - 1),
    height=st.integers(1, 9),
    width=st.integers(1, 9),
    bins=st.integers(1, 6),
)
def test_kernels_equal_references_on_random_streams(n: int, seed: int, height: int, width: int, bins: int) -> None:
    """Small frames and few distinct times, so pixels repeat and events share a time (ties)."""
    rng = np.random.default_rng(seed)
    x = rng.integers(0, width, n).astype(np.uint16)
    y = rng.integers(0, height, n).astype(np.uint16)
    p = rng.integers(0, 2, n).astype(np.uint8)
    t = rng.integers(0, 40, n).astype(np.int64)  # unsorted on purpose: the kernels do not rely on order
    np.testing.assert_array_equal(
        polarity_histogram(x, y, p, height, width), polarity_histogram_reference(x, y, p, height, width)
    )
    np.testing.assert_array_equal(
        voxel_grid(x, y, p, t, 3, 37, bins, height, width), voxel_grid_reference(x, y, p, t, 3, 37, bins, height, width)
    )
    np.testing.assert_array_equal(
        time_surface(x, y, p, t, 20, 7.5, height, width), time_surface_reference(x, y, p, t, 20, 7.5, height, width)
    )


# --- polarity histogram by hand -----------------------------------------------------------------------------------


@pytest.mark.parametrize(("count", "expected"), [(1, 1), (254, 254), (255, 255), (256, 255), (300, 255), (1000, 255)])
def test_histogram_saturates_never_wraps(count: int, expected: int) -> None:
    x, y, p, _ = _events([W - 1] * count, [H - 1] * count, [1] * count, [T0] * count)
    hist = polarity_histogram(x, y, p, H, W)
    assert hist[1, H - 1, W - 1] == expected
    assert int(hist.sum()) == expected


def test_channel_zero_is_off() -> None:
    x, y, p, _ = _events([1, 2, 2], [0, 3, 3], [0, 1, 1], [T0] * 3)
    hist = polarity_histogram(x, y, p, H, W)
    assert hist[0, 0, 1] == 1 and hist[1, 0, 1] == 0
    assert hist[1, 3, 2] == 2 and hist[0, 3, 2] == 0
    surface = time_surface(*_events([1], [0], [0], [T0]), T0, 1_000, H, W)
    assert surface[0, 0, 1] == 1 and surface[1, 0, 1] == 0


def test_corners_land_in_corners() -> None:
    x, y, p, _ = CASES["corners"]
    hist = polarity_histogram(x, y, p, H, W)
    for cx, cy in CORNERS:
        assert hist[0, cy, cx] == 1 and hist[1, cy, cx] == 1
    assert int(hist.sum()) == 8


def test_default_frame_is_dsec_640x480() -> None:
    x, y, p, _ = _events([639], [479], [1], [T0])
    hist = polarity_histogram(x, y, p)
    assert hist.shape == (2, 480, 640) and hist[1, 479, 639] == 1


def test_other_integer_dtypes_give_the_same_result() -> None:
    x, y, p, t = CASES["random"]
    np.testing.assert_array_equal(
        polarity_histogram(x.astype(np.int64), y.astype(np.int32), p.astype(np.int64), H, W),
        polarity_histogram(x, y, p, H, W),
    )


# --- voxel grid by hand -------------------------------------------------------------------------------------------


def test_voxel_grid_two_bins_at_window_edges() -> None:
    """bins = 2: tn = (t - t0) / (t1 - t0). An ON event at t0 is all in bin 0; an OFF event at t1 - 1 splits
    1/1000 : 999/1000; events at t1 and before t0 add nothing."""
    t0, t1 = T0, T0 + 1000
    x, y, p, t = _events([1, 2, 3, 4], [1, 1, 1, 1], [1, 0, 1, 1], [t0, t1 - 1, t1, t0 - 1])
    grid = voxel_grid(x, y, p, t, t0, t1, 2, H, W)
    assert grid[0, 1, 1] == 1.0 and grid[1, 1, 1] == 0.0
    assert grid[0, 1, 2] == np.float32(-(1 - 0.999)) and grid[1, 1, 2] == np.float32(-0.999)
    assert not grid[:, 1, 3:].any()
    assert math.isclose(float(grid.sum()), 1.0 - 1.0, abs_tol=1e-6)


def test_voxel_grid_bin_centres_and_accumulation() -> None:
    """bins = 3 over 1000 us: t0 + 500 is exactly bin 1, t0 + 250 is half bin 0 and half bin 1; polarities sum."""
    t0, t1 = 0, 1000
    x, y, p, t = _events([0, 0, 0, 5], [0, 0, 0, 5], [1, 1, 0, 1], [500, 500, 500, 250])
    grid = voxel_grid(x, y, p, t, t0, t1, 3, H, W)
    np.testing.assert_array_equal(grid[:, 0, 0], [0.0, 1.0, 0.0])
    np.testing.assert_array_equal(grid[:, 5, 5], [0.5, 0.5, 0.0])


def test_voxel_grid_one_bin_sums_polarity() -> None:
    x, y, p, t = _events([7, 7, 7], [2, 2, 2], [1, 1, 0], [T0, T0 + 400, T0 + 999])
    grid = voxel_grid(x, y, p, t, T0, T0 + 1000, 1, H, W)
    assert grid.shape == (1, H, W) and grid[0, 2, 7] == 1.0 and int(np.count_nonzero(grid)) == 1


@pytest.mark.parametrize(("t0", "t1", "bins"), [(10, 10, 2), (10, 5, 2), (0, 10, 0)])
def test_voxel_grid_rejects_bad_window(t0: int, t1: int, bins: int) -> None:
    x, y, p, t = CASES["single"]
    for f in (voxel_grid, voxel_grid_reference):
        with pytest.raises(ValueError):
            f(x, y, p, t, t0, t1, bins, H, W)


# --- time surface by hand -----------------------------------------------------------------------------------------


def test_time_surface_by_hand() -> None:
    """Pixel (1, 1): event exactly tau before t_ref -> exp(-1); pixel (2, 1): event at t_ref -> 1; pixel (3, 1):
    only an event after t_ref -> 0; pixel (4, 1): the latest of three events counts, in whatever order."""
    tau, t_ref = 2_000, T0 + 10_000
    x, y, p, t = _events(
        [1, 2, 3, 4, 4, 4],
        [1] * 6,
        [1] * 6,
        [t_ref - tau, t_ref, t_ref + 1, t_ref - 4 * tau, t_ref - tau // 2, t_ref - 3 * tau],
    )
    for f in (time_surface, time_surface_reference):
        surface = f(x, y, p, t, t_ref, tau, H, W)
        assert surface[1, 1, 1] == np.float32(math.exp(-1))
        assert surface[1, 1, 2] == 1.0
        assert surface[1, 1, 3] == 0.0
        assert surface[1, 1, 4] == np.float32(math.exp(-0.5))
        assert int(np.count_nonzero(surface)) == 3


@pytest.mark.parametrize("tau", [0, -1.0])
def test_time_surface_rejects_bad_tau(tau: float) -> None:
    with pytest.raises(ValueError):
        time_surface(*CASES["single"], T0, tau, H, W)


# --- RENet-style image --------------------------------------------------------------------------------------------


def test_renet_image_rule_by_hand() -> None:
    """White background; ON reddens, OFF blues, two events of one polarity saturate at the default step 128; both
    polarities darken the green."""
    x, y, p, _ = _events([0, 1, 1, 2, 3, 3], [0] * 6, [1, 1, 1, 0, 1, 0], [T0] * 6)
    image = renet_image(x, y, p, H, W)
    assert image.dtype == np.uint8 and image.shape == (3, H, W)
    np.testing.assert_array_equal(image[:, 0, 0], [255, 127, 127])  # one ON
    np.testing.assert_array_equal(image[:, 0, 1], [255, 0, 0])  # two ON: red
    np.testing.assert_array_equal(image[:, 0, 2], [127, 127, 255])  # one OFF
    np.testing.assert_array_equal(image[:, 0, 3], [127, 0, 127])  # one of each
    assert (image[:, 1:, :] == 255).all() and (image[:, 0, 4:] == 255).all()


def test_renet_image_step_and_saturation() -> None:
    x, y, p, _ = CASES["saturating"]  # 300 ON at (2, 1), 256 OFF at (9, 8)
    image = renet_image(x, y, p, H, W, step=1)
    np.testing.assert_array_equal(image[:, 1, 2], [255, 0, 0])
    np.testing.assert_array_equal(image[:, 8, 9], [0, 0, 255])
    single = renet_image(*CASES["single"][:3], H, W, step=1)
    np.testing.assert_array_equal(single[:, 4, 3], [255, 254, 254])
    with pytest.raises(ValueError):
        renet_image(x, y, p, H, W, step=0)


# --- user errors --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("ex", "ey"), [(W, 0), (0, H), (-1, 0)])
def test_events_outside_the_frame_raise(ex: int, ey: int) -> None:
    x, y = np.array([1, ex], np.int64), np.array([1, ey], np.int64)
    p, t = np.array([1, 0], np.uint8), np.array([T0, T0 + 1], np.int64)
    calls = [
        lambda: polarity_histogram(x, y, p, H, W),
        lambda: polarity_histogram_reference(x, y, p, H, W),
        lambda: voxel_grid(x, y, p, t, T0, T0 + 10, 2, H, W),
        lambda: voxel_grid_reference(x, y, p, t, T0, T0 + 10, 2, H, W),
        lambda: time_surface(x, y, p, t, T0 + 10, 5.0, H, W),
        lambda: time_surface_reference(x, y, p, t, T0 + 10, 5.0, H, W),
    ]
    for call in calls:
        with pytest.raises(ValueError, match="outside"):
            call()


def test_columns_of_different_length_raise() -> None:
    x, y, p, t = CASES["random"]
    with pytest.raises(ValueError, match="length"):
        polarity_histogram(x, y[:-1], p, H, W)
    with pytest.raises(ValueError, match="length"):
        voxel_grid(x, y, p, t[:-1], T0, T0 + SPAN, 3, H, W)


# --- registry -----------------------------------------------------------------------------------------------------

PARAMS = {"polarity_histogram": {}, "voxel_grid": {"bins": 5}, "time_surface": {"tau_us": 10_000}, "renet_image": {}}


def test_registry_names_every_representation() -> None:
    assert set(REPRESENTATIONS) == set(PARAMS)
    assert all(name == r.name for name, r in REPRESENTATIONS.items())


@pytest.mark.parametrize("name", PARAMS)
def test_represent_builds_each_by_name(name: str) -> None:
    rep = representation(name, **PARAMS[name])
    out = represent(name, *CASES["random"], T0, T0 + SPAN, H, W, **PARAMS[name])
    assert out.shape == (rep.channels, H, W)
    assert out.dtype == rep.dtype
    assert representation(name, **rep.params()) == rep
    assert out.any()


def test_represent_uses_the_window_and_its_end_as_reference_time() -> None:
    x, y, p, t = CASES["random"]
    t0, t1 = T0 + 10_000, T0 + 20_000
    inside = (t >= t0) & (t < t1)
    xi, yi, pi, ti = x[inside], y[inside], p[inside], t[inside]
    np.testing.assert_array_equal(
        represent("polarity_histogram", x, y, p, t, t0, t1, H, W), polarity_histogram(xi, yi, pi, H, W)
    )
    np.testing.assert_array_equal(
        represent("voxel_grid", x, y, p, t, t0, t1, H, W, bins=3), voxel_grid(x, y, p, t, t0, t1, 3, H, W)
    )
    np.testing.assert_array_equal(
        represent("time_surface", x, y, p, t, t0, t1, H, W, tau_us=3_000), time_surface(xi, yi, pi, ti, t1, 3_000, H, W)
    )
    np.testing.assert_array_equal(
        represent("renet_image", x, y, p, t, t0, t1, H, W, step=64), renet_image(xi, yi, pi, H, W, step=64)
    )


def test_represent_rejects_unknown_name() -> None:
    with pytest.raises(DsecmodError, match="polarity_histogram"):
        represent("frames", *CASES["single"], T0, T0 + SPAN, H, W)


@pytest.mark.parametrize(
    "name, params",
    [
        ("voxel_grid", {}),
        ("voxel_grid", {"bins": 0}),
        ("voxel_grid", {"bins": 2.5}),
        ("time_surface", {"tau_us": -1}),
        ("renet_image", {"step": 300}),
        ("polarity_histogram", {"bins": 3}),
    ],
)
def test_representation_refuses_parameters_that_do_not_fit(name: str, params: dict) -> None:
    with pytest.raises(DsecmodError, match=f"do not fit {name}"):
        representation(name, **params)


def test_only_event_counts_serve_training() -> None:
    assert [n for n, r in REPRESENTATIONS.items() if r.counts] == ["polarity_histogram"]
    representation("polarity_histogram").require_counts("the models")
    with pytest.raises(DsecmodError, match="the models take event counts, and voxel_grid"):
        representation("voxel_grid", bins=3).require_counts("the models")


def test_mapped_histogram_equals_rectifying_first() -> None:
    """The fused path of `dsecmod convert` (map and count at once) against rectify-then-count."""
    from dsecmod.dsec.rectify import RectifyMap
    from dsecmod.events.record import Events
    from dsecmod.events.representations import mapped_polarity_histogram, polarity_histogram
    from dsecmod.geometry.align import EventRectifier
    from dsecmod.synth.calibration import synthetic_calibration

    rectifier = EventRectifier.create(RectifyMap.from_calibration(synthetic_calibration()))
    rng = np.random.default_rng(4)
    n = 200_000
    events = Events(
        x=rng.integers(0, 640, n).astype(np.uint16),
        y=rng.integers(0, 480, n).astype(np.uint16),
        p=rng.integers(0, 2, n).astype(np.uint8),
        t=np.arange(n, dtype=np.int64),
    )
    rectified, dropped = rectifier.rectify(events)
    assert dropped > 0
    fused = mapped_polarity_histogram(events.x, events.y, events.p, rectifier.lut, 640, 480, 640)
    np.testing.assert_array_equal(fused, polarity_histogram(rectified.x, rectified.y, rectified.p, 480, 640))
    with pytest.raises(ValueError, match="outside"):
        mapped_polarity_histogram(
            np.array([640], np.uint16), np.array([0], np.uint16), np.array([1], np.uint8), rectifier.lut
        )
