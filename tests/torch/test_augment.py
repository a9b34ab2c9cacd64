"""Augmentations keep boxes on their objects, are the same on every stream, leave events out of the jitter;
the count resampling keeps events, and an isolated event stays visible in the uint8 event levels."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from dsecmod.errors import DsecmodError
from dsecmod.model.inputs import EVENT_LEVEL_STEPS, EVENT_LEVELS, quantise_events
from dsecmod.shardformat.records import ClipLabels, ClipMeta, ClipWindows, FrameLabels
from dsecmod.torch.augment import (
    AugmentConfig,
    View,
    augment,
    geometric,
    random_view,
    resample_counts,
    resample_events,
    resample_rgb,
    resize,
    transform_boxes,
)
from dsecmod.torch.clips import Clip, InputClip, make_clip

OUT = (288, 288)
BOXES = [[100.0, 120.0, 220.0, 260.0], [110.0, 125.0, 230.0, 265.0], [120.0, 130.0, 240.0, 270.0]]


def drawn_clip() -> Clip:
    """K = 3 frames, one moving track whose box is drawn: RGB (200, 30, 30) and 4 events a pixel in every window
    channel inside it, black and empty outside; a second track only in frame 0."""
    rgb = np.zeros((3, 480, 640, 3), np.uint8)
    events = {w: np.zeros((3, 2, 480, 640), np.uint8) for w in ("exposure", "interval")}
    for k, (x1, y1, x2, y2) in enumerate(BOXES):
        rgb[k, int(y1) : int(y2), int(x1) : int(x2)] = (200, 30, 30)
        for e in events.values():
            e[k, :, int(y1) : int(y2), int(x1) : int(x2)] = 4
    labels = {"boxes": [[b] for b in BOXES], "classes": [["car"]] * 3, "track_ids": [[5]] * 3, "moving": [[1]] * 3}
    labels["boxes"][0].append([500.0, 50.0, 560.0, 90.0])
    for name, value in (("classes", "pedestrian"), ("track_ids", 9), ("moving", 0)):
        labels[name][0] = labels[name][0] + [value]
    per_frame = [
        FrameLabels.of(
            labels["boxes"][k],
            labels["classes"][k],
            [0] * len(labels["classes"][k]),
            labels["track_ids"][k],
            labels["moving"][k],
        )
        for k in range(3)
    ]
    times = (0, 50_000, 100_000)
    window = ClipWindows(times, times, (0, 0, 0))
    meta = ClipMeta(
        "s",
        "train",
        "day",
        0,
        (0, 1, 2),
        times,
        times,
        times,
        {w: window for w in events},
        "rectified",
        "polarity_histogram",
    )
    return make_clip("s/000000", rgb, events, ClipLabels.of([0, 1, 2], per_frame), meta)


def assert_box_covers_drawing(clip: InputClip, rgb: bool) -> None:
    """In every frame: the drawing lies inside the box (1 px of resampling blur) and fills its inside."""
    i = int(np.flatnonzero(clip.track_ids == 5)[0])
    for k in range(clip.K):
        x1, y1, x2, y2 = clip.boxes[i, k]
        images = [(e[k, c], 0) for e in clip.event_levels.values() for c in (0, 1)]
        for image, threshold in images + ([(clip.rgb[k, ..., 0], 150)] if rgb else []):
            ys, xs = np.nonzero(image > threshold)
            assert xs.min() >= x1 - 1.01 and xs.max() + 1 <= x2 + 1.01 and ys.min() >= y1 - 1.01
            assert ys.max() + 1 <= y2 + 1.01
            inside = image[int(np.ceil(y1)) + 1 : int(y2) - 1, int(np.ceil(x1)) + 1 : int(x2) - 1]
            assert inside.size and inside.min() > threshold


def test_resize_maps_boxes_with_the_pixels() -> None:
    clip = resize(drawn_clip(), OUT)
    assert clip.rgb.shape == (3, *OUT, 3) and clip.event_levels["exposure"].shape == (3, 2, *OUT)
    np.testing.assert_allclose(clip.boxes[0, 0], np.array(BOXES[0]) * ([288 / 640, 288 / 480] * 2), rtol=1e-6)
    assert_box_covers_drawing(clip, rgb=True)


def test_flip_is_a_mirror_and_twice_the_identity() -> None:
    once = geometric(drawn_clip(), View.whole((480, 640)), OUT, flip=True)
    plain = resize(drawn_clip(), OUT)
    np.testing.assert_array_equal(once.rgb, plain.rgb[:, :, ::-1])
    for w in plain.event_levels:
        np.testing.assert_array_equal(once.event_levels[w], plain.event_levels[w][..., ::-1])
    np.testing.assert_array_equal(resample_rgb(once.rgb, View.whole(OUT), OUT, flip=True), plain.rgb)  # twice
    np.testing.assert_allclose(transform_boxes(once.boxes, View.whole(OUT), OUT, flip=True), plain.boxes, atol=1e-4)
    assert not np.allclose(np.nan_to_num(once.boxes), np.nan_to_num(plain.boxes))
    assert_box_covers_drawing(once, rgb=True)
    counts = drawn_clip().event_counts["exposure"]
    whole = View.whole((480, 640))
    mirrored = resample_counts(counts, whole, (480, 640), flip=True)
    np.testing.assert_array_equal(mirrored, counts[..., ::-1])
    np.testing.assert_array_equal(resample_counts(mirrored.astype(np.uint8), whole, (480, 640), flip=True), counts)


@pytest.mark.parametrize("seed", range(12))
def test_random_views_keep_boxes_on_their_objects(seed: int) -> None:
    clip = augment(drawn_clip(), OUT, AugmentConfig(jitter=0.0), np.random.default_rng(seed))
    if 5 in clip.track_ids:
        assert_box_covers_drawing(clip, rgb=True)
    else:  # the track left the view in some frame: gone from every frame, pixels of it may remain
        assert clip.boxes.shape[1:] == (3, 4)
    assert len(clip.classes) == len(clip.track_ids) == len(clip.boxes) == len(clip.moving)
    assert np.all((clip.boxes[..., 0::2] >= 0) & (clip.boxes[..., 0::2] <= 288) | np.isnan(clip.boxes[..., 0::2]))


def test_a_track_leaving_the_view_goes_from_every_frame() -> None:
    view = View(300.0, 0.0, 340.0, 255.0)  # the right part of the top: the frame-0-only track 9 is in it
    inside = geometric(drawn_clip(), view, OUT)
    assert 9 in inside.track_ids and 5 not in inside.track_ids  # track 5 reaches y 260..270 > 255 in no frame inside
    left = geometric(drawn_clip(), View(0.0, 0.0, 400.0, 300.0), OUT)
    assert 5 in left.track_ids and 9 not in left.track_ids


def test_clips_of_other_than_counts_are_refused_before_resampling() -> None:
    clip = drawn_clip()
    voxels = replace(
        clip,
        event_counts={w: e.astype(np.float32) for w, e in clip.event_counts.items()},
        meta=replace(clip.meta, representation="voxel_grid"),
    )
    with pytest.raises(DsecmodError, match="voxel_grid tensors are not"):
        resize(voxels, (240, 320))


def test_jitter_changes_rgb_only() -> None:
    config = AugmentConfig(jitter=1.0)
    for seed in range(4):
        jittered = augment(drawn_clip(), OUT, config, np.random.default_rng(seed))
        plain = augment(drawn_clip(), OUT, replace(config, jitter=0.0), np.random.default_rng(seed))
        for w in plain.event_levels:
            np.testing.assert_array_equal(jittered.event_levels[w], plain.event_levels[w])
        np.testing.assert_array_equal(jittered.boxes, plain.boxes)
        assert not np.array_equal(jittered.rgb, plain.rgb)


def test_count_resampling_keeps_every_event() -> None:
    rng = np.random.default_rng(0)
    counts = (rng.random((2, 480, 640)) < 0.01).astype(np.uint8)
    out = resample_counts(counts, View.whole((480, 640)), OUT)
    assert out.dtype == np.float32 and out.sum() == pytest.approx(counts.sum(), rel=1e-5)
    assert out.max() < 1.01 * 640 * 480 / 288**2  # shared, not summed onto a few pixels
    half = resample_counts(counts, View(0.0, 0.0, 320.0, 480.0), (480, 320))  # scale 1: the left half as it is
    np.testing.assert_array_equal(half, counts[:, :, :320])


@pytest.mark.parametrize("seed", range(4))
def test_event_levels_are_the_quantised_resampled_counts(seed: int) -> None:
    rng = np.random.default_rng(seed)
    counts = ((rng.random((3, 2, 480, 636)) < 0.05) * rng.integers(1, 256, (3, 2, 480, 636))).astype(np.uint8)
    view, flip = random_view((480, 636), (0.6, 1.5), rng), bool(seed % 2)
    for out_hw in (OUT, (480, 640)):  # a downscale (two taps a pixel) and, for crops, an upscale
        levels = resample_events(counts, view, out_hw, flip)
        assert levels.dtype == np.uint8 and levels.shape == (3, 2, *out_hw)
        np.testing.assert_array_equal(levels, quantise_events(resample_counts(counts, view, out_hw, flip)))


def test_an_isolated_event_stays_visible() -> None:
    rng = np.random.default_rng(1)
    views = [View.whole((480, 640)), View(-160.0, -120.0, 960.0, 720.0), View(100.0, 50.0, 384.0, 288.0)]
    quarter = EVENT_LEVELS[EVENT_LEVEL_STEPS // 4]  # a source pixel keeps >= 1/4 of itself in some output pixel
    assert quarter >= 10
    for view in views:
        for y, x in zip(rng.integers(50, 338, 20), rng.integers(100, 484, 20)):
            one = np.zeros((1, 480, 640), np.uint8)
            one[0, y, x] = 1
            levels = resample_events(one, view, OUT, flip=bool(x % 2))
            assert levels.max() >= quarter and levels.sum() > 0
