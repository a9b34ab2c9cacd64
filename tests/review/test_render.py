"""Event windows as colour images: the fast table path equals the plain float path; every representation draws."""

from __future__ import annotations

import numpy as np
import pytest

from dsecmod.events.representations import REPRESENTATIONS, represent
from dsecmod.review.render import COUNT_FULL_SCALE, DrawnBox, _colour, _ramp, draw_boxes, window_image


def test_histogram_lookup_equals_the_float_reference() -> None:
    rng = np.random.default_rng(0)
    tensor = rng.integers(0, 256, (2, 48, 64)).astype(np.uint8)
    tensor[:, rng.random((48, 64)) < 0.7] = 0  # sparse, like events
    expected = _colour(_ramp(np.minimum(tensor[1], COUNT_FULL_SCALE)), _ramp(np.minimum(tensor[0], COUNT_FULL_SCALE)))
    np.testing.assert_array_equal(window_image(tensor, "levels"), expected)


def test_polarity_colours() -> None:
    tensor = np.zeros((2, 4, 4), np.uint8)
    tensor[1, 0, 0] = 9  # ON only
    tensor[0, 1, 1] = 9  # OFF only
    tensor[:, 2, 2] = 1  # one of each
    image = window_image(tensor, "levels")
    assert image.shape == (4, 4, 3) and image.dtype == np.uint8
    assert image[0, 0, 0] > 200 and image[0, 0, 2] < 100  # red
    assert image[1, 1, 2] > 200 and image[1, 1, 0] < 100  # blue
    assert 0 < image[2, 2, 0] < 255 and 0 < image[2, 2, 2] < 255  # both, fainter than saturation
    assert not image[3, 3].any()  # no event: black


@pytest.mark.parametrize(
    "name, params",
    [
        ("polarity_histogram", {}),
        ("voxel_grid", {"bins": 5}),
        ("time_surface", {"tau_us": 20_000}),
        ("renet_image", {}),
    ],
)
def test_every_representation_draws(make_events, name: str, params: dict) -> None:
    events = make_events(5_000, span_us=40_000)
    tensor = represent(
        name, events.x, events.y, events.p, events.t, int(events.t[0]), int(events.t[-1]) + 1, 480, 640, **params
    )
    image = window_image(tensor, REPRESENTATIONS[name].drawing)
    assert image.shape == (480, 640, 3) and image.dtype == np.uint8
    assert image.any()


def test_boxes_are_drawn_where_they_are() -> None:
    image = np.zeros((100, 100, 3), np.uint8)
    out = draw_boxes(
        image, [DrawnBox(20, 30, 60, 70, (0, 255, 0)), DrawnBox(5, 5, 15, 15, (255, 0, 0), dashed=True)], scale=1.0
    )
    assert not image.any()  # a copy
    assert out[30, 40, 1] > 200 and out[50, 20, 1] > 200 and out[50, 40].sum() == 0  # edges, not inside
    assert out[5, 6, 0] > 200 and out[5, 11, 0] == 0  # dashes: on, then off
