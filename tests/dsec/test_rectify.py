"""rectify_map.h5 and its rebuild from cam_to_cam.yaml (radtan)."""

from __future__ import annotations

from pathlib import Path

import cv2
import h5py
import numpy as np
import pytest

from dsecmod.dsec.calibration import read_calibration
from dsecmod.dsec.rectify import RectifyMap
from dsecmod.errors import DsecmodError
from dsecmod.geometry.radtan import project_rectified_to_raw

CALIBRATIONS = ["interlaken_00_c", "zurich_city_group_00_01_02_03_09_10_12_14"]


@pytest.mark.parametrize("folder", CALIBRATIONS)
def test_rebuilt_map_agrees_with_cv2_undistort_points(realdata: Path, folder: str) -> None:
    calib = read_calibration(realdata / "dsec" / folder / "cam_to_cam.yaml")
    rectify = RectifyMap.from_calibration(calib)
    assert rectify.xy.shape == (480, 640, 2) and rectify.xy.dtype == np.float32
    raw, rect = calib.cameras["cam0"], calib.cameras["camRect0"]
    xs, ys = np.meshgrid(np.arange(640.0), np.arange(480.0))
    points = np.stack([xs.ravel(), ys.ravel()], 1).reshape(-1, 1, 2)
    reference = cv2.undistortPoints(points, raw.K, raw.distortion, R=calib.R_rect["R_rect0"], P=rect.K)
    np.testing.assert_allclose(rectify.xy, reference.reshape(480, 640, 2), atol=2e-3)
    # and it inverts the forward distortion model exactly: rectified -> raw gives the pixel back
    u, v = project_rectified_to_raw(
        rectify.xy[..., 0].astype(float),
        rectify.xy[..., 1].astype(float),
        rect.K,
        calib.R_rect["R_rect0"],
        raw.K,
        raw.distortion,
    )
    assert np.abs(u - xs).max() < 1e-3 and np.abs(v - ys).max() < 1e-3


def test_map_is_a_plausible_forward_map(realdata: Path) -> None:
    rectify = RectifyMap.from_calibration(read_calibration(realdata / "dsec/interlaken_00_c/cam_to_cam.yaml"))
    centre = rectify.xy[240, 320]
    assert np.all(np.abs(centre - [320, 240]) < 30)  # near the middle, little moves
    corner_shift = np.linalg.norm(rectify.xy[0, 0] - [0, 0])
    assert corner_shift > np.linalg.norm(centre - [320, 240])  # distortion grows towards the corners


def test_h5_round_trip_and_apply(tmp_path: Path, realdata: Path) -> None:
    rectify = RectifyMap.from_calibration(read_calibration(realdata / "dsec/interlaken_00_c/cam_to_cam.yaml"))
    path = tmp_path / "rectify_map.h5"
    rectify.write(path)
    with h5py.File(path, "r") as f:
        assert list(f) == ["rectify_map"] and f["rectify_map"].shape == (480, 640, 2)
        assert f["rectify_map"].dtype == np.float32
    loaded = RectifyMap.from_h5(path)
    np.testing.assert_array_equal(loaded.xy, rectify.xy)
    rng = np.random.default_rng(0)
    x = rng.integers(0, 640, 1000).astype(np.uint16)
    y = rng.integers(0, 480, 1000).astype(np.uint16)
    xr, yr = loaded.apply(x, y)
    np.testing.assert_array_equal(xr, rectify.xy[y, x, 0])
    np.testing.assert_array_equal(yr, rectify.xy[y, x, 1])


def test_bad_rectify_map_files(tmp_path: Path) -> None:
    with pytest.raises(DsecmodError, match="not found"):
        RectifyMap.from_h5(tmp_path / "missing.h5")
    path = tmp_path / "rectify_map.h5"
    with h5py.File(path, "w") as f:
        f["something_else"] = np.zeros(3)
    with pytest.raises(DsecmodError, match="no dataset 'rectify_map'"):
        RectifyMap.from_h5(path)
    with h5py.File(path, "w") as f:
        f["rectify_map"] = np.zeros((480, 640), np.float32)
    with pytest.raises(DsecmodError, match="shape"):
        RectifyMap.from_h5(path)
