"""RGB -> event-frame alignment, event rectification and box transforms, checked against DSEC-Detection's published
distorted frame, plain numpy references and the calibration's own geometry."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest

from dsecmod.commands import align as align_cli
from dsecmod.dsec.calibration import Calibration, read_calibration
from dsecmod.dsec.images import read_rgb, write_rgb_png
from dsecmod.dsec.rectify import RectifyMap
from dsecmod.errors import DsecmodError
from dsecmod.events.record import Events
from dsecmod.geometry.align import EventRectifier, RgbAligner, rectify_events
from dsecmod.geometry.boxes import box_outline, distorted_to_rectified_boxes, rectified_to_distorted_boxes
from dsecmod.geometry.homography import apply_homography, rgb_to_event_homography
from dsecmod.geometry.radtan import project_rectified_to_raw
from tests.conftest import real_file


@pytest.fixture(scope="module")
def seq() -> Path:
    return real_file("dsec/interlaken_00_c")


@pytest.fixture(scope="module")
def calib(seq: Path) -> Calibration:
    return read_calibration(seq / "cam_to_cam.yaml")


@pytest.fixture(scope="module")
def rectify_map(calib: Calibration) -> RectifyMap:
    return RectifyMap.from_calibration(calib)


@pytest.fixture(scope="module")
def rectified_rgb(seq: Path) -> np.ndarray:
    return read_rgb(seq / "images_left_rectified_000000.png")


def agreement(aligner: RgbAligner, warped: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """Pearson correlation and mean absolute difference over all channels of the pixels that sample the RGB frame."""
    w, h = aligner.rgb_size
    inside = (aligner.map_x >= 0) & (aligner.map_x <= w - 1) & (aligner.map_y >= 0) & (aligner.map_y <= h - 1)
    a = warped[inside].astype(np.float64).ravel()
    b = reference[inside].astype(np.float64).ravel()
    return float(np.corrcoef(a, b)[0, 1]), float(np.abs(a - b).mean())


# ---- RGB -> event frame --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("interpolation", "min_corr", "max_mad"), [("linear", 0.999, 1.0), ("cubic", 0.9999, 0.1)])
def test_warp_reproduces_dsec_detection_distorted_frame(
    seq: Path,
    calib: Calibration,
    rectify_map: RectifyMap,
    rectified_rgb: np.ndarray,
    interpolation: str,
    min_corr: float,
    max_mad: float,
) -> None:
    published = read_rgb(seq / "images_left_distorted_000000.png")
    aligner = RgbAligner.create(calib, "distorted", rectify_map, interpolation)  # type: ignore[arg-type]
    warped = aligner.warp(rectified_rgb)
    assert warped.shape == published.shape == (480, 640, 3) and warped.dtype == np.uint8
    corr, mad = agreement(aligner, warped, published)
    print(f"{interpolation}: correlation {corr:.6f}, mean abs difference {mad:.4f} grey levels")
    assert corr >= min_corr and mad < max_mad


def test_r10_untransposed_would_fail(
    calib: Calibration, rectify_map: RectifyMap, rectified_rgb: np.ndarray, seq: Path
) -> None:
    """The key test can fail: with R_10 in place of R_10ᵀ the warp no longer matches the published frame."""
    published = read_rgb(seq / "images_left_distorted_000000.png")
    T_wrong = calib.T_10.copy()
    T_wrong[:3, :3] = calib.R_10.T  # rgb_to_event_homography transposes it back: H uses R_10
    wrong = dataclasses.replace(calib, T_10=T_wrong)
    aligner = RgbAligner.create(wrong, "distorted", rectify_map)
    corr, _ = agreement(aligner, aligner.warp(rectified_rgb), published)
    print(f"R_10 instead of R_10ᵀ: correlation {corr:.4f}")
    assert corr < 0.8


def test_homography_maps_camrect1_principal_ray_like_the_full_transform(calib: Calibration) -> None:
    """A far point on camRect1's optical axis, moved through the full 4x4 inverse of T_10 (which maps cam0 into
    cam1), lands where H sends camRect1's principal point; with R_10 in place of R_10ᵀ it does not."""
    K1, K0 = calib.cameras["camRect1"].K, calib.cameras["camRect0"].K
    point_rect1 = np.array([0.0, 0.0, 1e6])
    point_cam1 = calib.R_rect1.T @ point_rect1
    point_cam0 = (np.linalg.inv(calib.T_10) @ np.append(point_cam1, 1.0))[:3]
    expected = K0 @ calib.R_rect0 @ point_cam0
    expected = expected[:2] / expected[2]
    H = rgb_to_event_homography(calib)
    u, v = apply_homography(H, np.array(K1[0, 2]), np.array(K1[1, 2]))
    assert np.hypot(u - expected[0], v - expected[1]) < 1e-3
    H_wrong = K0 @ calib.R_rect0 @ calib.R_10 @ calib.R_rect1.T @ np.linalg.inv(K1)
    u, v = apply_homography(H_wrong, np.array(K1[0, 2]), np.array(K1[1, 2]))
    assert np.hypot(u - expected[0], v - expected[1]) > 5.0
    # both cameras look ahead: the RGB principal point lands near the event camera's
    assert np.hypot(expected[0] - K0[0, 2], expected[1] - K0[1, 2]) < 40


def test_rectified_target_is_the_event_frame_and_agrees_with_warp_perspective(
    calib: Calibration, rectified_rgb: np.ndarray
) -> None:
    aligner = RgbAligner.create(calib, "rectified", interpolation="linear")
    warped = aligner.warp(rectified_rgb)
    assert warped.shape == (480, 640, 3) and warped.dtype == np.uint8 and aligner.size == (640, 480)
    reference = cv2.warpPerspective(
        rectified_rgb,
        aligner.homography,
        (640, 480),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0,
    )
    diff = np.abs(warped.astype(int) - reference)
    assert diff.mean() < 0.1 and diff.max() <= 3  # fixed-point remap maps vs warpPerspective's own rounding
    u, v = apply_homography(aligner.homography, aligner.map_x.astype(float), aligner.map_y.astype(float))
    xs, ys = np.meshgrid(np.arange(640.0), np.arange(480.0))
    assert np.abs(u - xs).max() < 1e-3 and np.abs(v - ys).max() < 1e-3


@pytest.mark.parametrize("target", ["rectified", "distorted"])
def test_pixel_centres_a_blob_lands_where_the_geometry_says(
    calib: Calibration, rectify_map: RectifyMap, target: str
) -> None:
    """A Gaussian blob centred on RGB pixel (700, 520) appears, to a tenth of a pixel, where H (and for the
    distorted target the distortion model) sends that pixel centre: a half-pixel convention slip moves it 0.2-0.5 px."""
    xs, ys = np.meshgrid(np.arange(1440.0), np.arange(1080.0))
    blob = 250.0 * np.exp(-((xs - 700) ** 2 + (ys - 520) ** 2) / (2 * 6.0**2))
    rgb = np.repeat(np.round(blob).astype(np.uint8)[..., None], 3, axis=2)
    aligner = RgbAligner.create(calib, target, rectify_map)  # type: ignore[arg-type]
    out = aligner.warp(rgb)[..., 0].astype(np.float64)
    ex, ey = apply_homography(aligner.homography, np.array(700.0), np.array(520.0))
    if target == "distorted":
        ex, ey = project_rectified_to_raw(
            ex,
            ey,
            calib.cameras["camRect0"].K,
            calib.R_rect0,
            calib.cameras["cam0"].K,
            calib.cameras["cam0"].distortion,
        )
    ox, oy = np.meshgrid(np.arange(640.0), np.arange(480.0))
    weight = out * (np.hypot(ox - ex, oy - ey) < 12)
    cx, cy = (weight * ox).sum() / weight.sum(), (weight * oy).sum() / weight.sum()
    assert np.hypot(cx - ex, cy - ey) < 0.1


def test_warp_rejects_wrong_input(calib: Calibration) -> None:
    aligner = RgbAligner.create(calib, "rectified")
    with pytest.raises(ValueError, match="1440"):
        aligner.warp(np.zeros((480, 640, 3), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        aligner.warp(np.zeros((1080, 1440, 3), np.float32))
    with pytest.raises(ValueError, match="target"):
        RgbAligner.create(calib, "raw")  # type: ignore[arg-type]


# ---- events ---------------------------------------------------------------------------------------------------------


def reference_rectify(events: Events, rectify_map: RectifyMap) -> tuple[Events, int]:
    """The obvious numpy version: fancy-index the map, round to the nearest pixel, drop what lands outside."""
    xy = rectify_map.xy[events.y.astype(np.intp), events.x.astype(np.intp)]
    x, y = np.round(xy[:, 0]), np.round(xy[:, 1])
    keep = (x >= 0) & (x < 640) & (y >= 0) & (y < 480)
    kept = Events(x=x[keep].astype(np.uint16), y=y[keep].astype(np.uint16), p=events.p[keep], t=events.t[keep])
    return kept, int((~keep).sum())


def test_rectify_events_matches_the_numpy_reference(rectify_map: RectifyMap, make_events) -> None:
    events = make_events(300_000, seed=3)
    ours, dropped = rectify_events(events, rectify_map, "rectified")
    reference, reference_dropped = reference_rectify(events, rectify_map)
    assert dropped == reference_dropped > 0 and len(ours) == len(events) - dropped
    for field in ("x", "y", "p", "t"):
        a, b = getattr(ours, field), getattr(reference, field)
        assert a.dtype == b.dtype and np.array_equal(a, b), field


def test_rectifier_table_and_edge_cases(rectify_map: RectifyMap, make_events) -> None:
    rectifier = EventRectifier.create(rectify_map)
    assert rectifier.lut is not None and rectifier.lut.dtype == np.int32 and rectifier.lut.shape == (640 * 480,)
    # every sensor pixel once: the drop count is the number of pixels that round outside the image
    ys, xs = np.divmod(np.arange(640 * 480), 640)
    every = Events(
        x=xs.astype(np.uint16),
        y=ys.astype(np.uint16),
        p=np.zeros(xs.size, np.uint8),
        t=np.arange(xs.size, dtype=np.int64),
    )
    _, dropped = rectifier.rectify(every)
    assert dropped == int((rectifier.lut < 0).sum()) == reference_rectify(every, rectify_map)[1]
    # events that all land inside keep their p and t
    inside = every[rectifier.lut >= 0]
    moved, dropped = rectifier.rectify(inside)
    assert dropped == 0 and np.array_equal(moved.t, inside.t) and np.array_equal(moved.p, inside.p)
    empty, dropped = rectifier.rectify(Events.empty())
    assert len(empty) == 0 and dropped == 0
    events = make_events(1000)
    same, dropped = rectify_events(events, None, "distorted")
    assert same is events and dropped == 0
    bad = Events(
        x=np.array([640], np.uint16), y=np.array([0], np.uint16), p=np.zeros(1, np.uint8), t=np.zeros(1, np.int64)
    )
    with pytest.raises(ValueError, match="exceed"):
        rectifier.rectify(bad)
    with pytest.raises(ValueError, match="rectify map"):
        EventRectifier.create(None, "rectified")


# ---- boxes ----------------------------------------------------------------------------------------------------------


def random_boxes(rng: np.random.Generator, n: int, max_size: float, margin: float) -> np.ndarray:
    w, h = rng.uniform(4, max_size, n), rng.uniform(4, max_size, n)
    x1 = rng.uniform(margin, 640 - margin - w)
    y1 = rng.uniform(margin, 480 - margin - h)
    return np.stack([x1, y1, x1 + w, y1 + h], axis=1)


def test_box_round_trip_within_a_pixel(calib: Calibration) -> None:
    """Boxes up to 32 px, 40 px inside the image (nothing clipped): distorted -> rectified -> distorted moves no edge
    by a pixel (each way the bounding box of a bent outline grows a little, most near the corners)."""
    boxes = random_boxes(np.random.default_rng(0), 5000, max_size=32, margin=40)
    rect, valid = distorted_to_rectified_boxes(boxes, calib)
    back, valid_back = rectified_to_distorted_boxes(rect, calib)
    assert valid.all() and valid_back.all()
    error = np.abs(back - boxes).max(axis=1)
    assert error.max() < 1.0 and np.median(error) < 0.15


def test_box_round_trip_only_grows_and_tiny_boxes_follow_the_rectify_map(
    calib: Calibration, rectify_map: RectifyMap
) -> None:
    """Bent edges make the bounding box of a mapped outline grow, never shrink (where nothing is clipped); a tiny box
    around a sensor pixel lands on that pixel's rectify_map entry."""
    boxes = random_boxes(np.random.default_rng(1), 2000, max_size=200, margin=5)
    rect, _ = distorted_to_rectified_boxes(boxes, calib)
    unclipped = (rect[:, 0] > 0) & (rect[:, 1] > 0) & (rect[:, 2] < 640) & (rect[:, 3] < 480)
    back, _ = rectified_to_distorted_boxes(rect, calib)
    grow = np.concatenate([boxes[:, :2] - back[:, :2], back[:, 2:] - boxes[:, 2:]], axis=1)[unclipped]
    assert unclipped.sum() > 1000 and grow.min() > -1e-3
    px, py = np.array([20, 320, 620, 100]), np.array([20, 240, 460, 400])
    tiny = np.stack([px - 0.01, py - 0.01, px + 0.01, py + 0.01], axis=1).astype(float)
    rect, _ = distorted_to_rectified_boxes(tiny, calib)
    centre = np.stack([(rect[:, 0] + rect[:, 2]) / 2, (rect[:, 1] + rect[:, 3]) / 2], axis=1)
    np.testing.assert_allclose(centre, rectify_map.xy[py, px], atol=5e-3)


def test_real_dsec_detection_boxes_become_rectified_boxes_or_are_flagged(seq: Path, calib: Calibration) -> None:
    tracks = np.load(seq / "tracks.npy")
    assert len(tracks) == 934
    boxes = np.stack([tracks["x"], tracks["y"], tracks["x"] + tracks["w"], tracks["y"] + tracks["h"]], 1).astype(float)
    rect, valid = distorted_to_rectified_boxes(boxes, calib)
    print(f"{valid.sum()} of {len(valid)} real boxes valid in the rectified frame")
    assert rect.shape == (934, 4) and valid.sum() >= 900
    good = rect[valid]
    assert np.isfinite(good).all() and (good[:, 2] > good[:, 0]).all() and (good[:, 3] > good[:, 1]).all()
    assert (good[:, [0, 2]] >= 0).all() and (good[:, [0, 2]] <= 640).all()
    assert (good[:, [1, 3]] >= 0).all() and (good[:, [1, 3]] <= 480).all()
    # a dense reference (200 points a side) agrees with 16 points a side, and flagged boxes lie wholly outside
    x, y = box_outline(boxes, 200)
    raw, camrect = calib.cameras["cam0"], calib.cameras["camRect0"]
    pts = cv2.undistortPoints(
        np.stack([x.ravel(), y.ravel()], 1).reshape(-1, 1, 2), raw.K, raw.distortion, R=calib.R_rect0, P=camrect.K
    ).reshape(*x.shape, 2)
    dense = np.stack([pts[..., 0].min(1), pts[..., 1].min(1), pts[..., 0].max(1), pts[..., 1].max(1)], 1)
    np.testing.assert_allclose(good, np.clip(dense, 0, [640, 480, 640, 480])[valid], atol=0.05)
    outside = (dense[:, 0] >= 640) | (dense[:, 2] <= 0) | (dense[:, 1] >= 480) | (dense[:, 3] <= 0)
    assert np.array_equal(outside, ~valid)


def test_boxes_reject_bad_shape_and_handle_empty(calib: Calibration) -> None:
    with pytest.raises(ValueError, match=r"\(N, 4\)"):
        distorted_to_rectified_boxes(np.zeros((3, 5)), calib)
    out, valid = rectified_to_distorted_boxes(np.empty((0, 4)), calib)
    assert out.shape == (0, 4) and valid.shape == (0,)


# ---- dsecmod align ---------------------------------------------------------------------------------------------------


def parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    align_cli.configure(parser)
    return parser.parse_args(list(argv))


@pytest.mark.parametrize("target", ["rectified", "distorted"])
def test_align_cli_writes_an_event_frame_png(
    seq: Path, rectify_map: RectifyMap, tmp_path: Path, capsys: pytest.CaptureFixture[str], target: str
) -> None:
    out = tmp_path / f"{target}.png"
    map_path = tmp_path / "rectify_map.h5"
    rectify_map.write(map_path)
    argv = [
        str(seq / "images_left_rectified_000000.png"),
        "--calib",
        str(seq / "cam_to_cam.yaml"),
        "--target",
        target,
        "--out",
        str(out),
    ]
    if target == "distorted":
        argv += ["--rectify-map", str(map_path)]
    assert align_cli.main(parse(*argv)) == 0
    assert read_rgb(out).shape == (480, 640, 3)
    line = capsys.readouterr().out.strip()
    assert len(line.splitlines()) == 1 and target in line and str(out) in line and "H camRect1->camRect0" in line


def test_align_cli_bad_input_names_the_file(seq: Path, tmp_path: Path) -> None:
    image, calib = seq / "images_left_rectified_000000.png", seq / "cam_to_cam.yaml"
    out = str(tmp_path / "out.png")
    missing = tmp_path / "missing.png"
    with pytest.raises(DsecmodError) as err:
        align_cli.main(parse(str(missing), "--calib", str(calib), "--out", out))
    assert str(missing) in str(err.value) and err.value.fix
    small = tmp_path / "small.png"
    write_rgb_png(small, np.zeros((480, 640, 3), np.uint8))
    with pytest.raises(DsecmodError, match="1440x1080") as err:
        align_cli.main(parse(str(small), "--calib", str(calib), "--out", out))
    assert str(small) in str(err.value)
    broken = tmp_path / "cam_to_cam.yaml"
    broken.write_text("intrinsics: [1, 2\n")
    with pytest.raises(DsecmodError) as err:
        align_cli.main(parse(str(image), "--calib", str(broken), "--out", out))
    assert str(broken) in str(err.value)
    no_map = tmp_path / "rectify_map.h5"
    with pytest.raises(DsecmodError) as err:
        align_cli.main(
            parse(
                str(image), "--calib", str(calib), "--target", "distorted", "--rectify-map", str(no_map), "--out", out
            )
        )
    assert str(no_map) in str(err.value)
    assert not Path(out).exists()
