"""cam_to_cam.yaml / cam_to_lidar.yaml: real DSEC files parse to the known values and are written back byte for byte."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from dsecmod.dsec.calibration import (
    CAMERA_NAMES,
    Calibration,
    calibration_from_dict,
    calibration_to_dict,
    read_calibration,
    read_cam_to_lidar,
    write_calibration,
)
from dsecmod.errors import DsecmodError
from tests.conftest import REALDATA, real_file

DSEC = REALDATA / "dsec"
INTERLAKEN = DSEC / "interlaken_00_c" / "cam_to_cam.yaml"
ZURICH = DSEC / "zurich_city_group_00_01_02_03_09_10_12_14" / "cam_to_cam.yaml"
LIDAR = DSEC / "interlaken_00_c" / "cam_to_lidar.yaml"
REAL_FILES = [pytest.param(INTERLAKEN, id="interlaken"), pytest.param(ZURICH, id="zurich")]


def real_dict() -> dict[str, Any]:
    return yaml.safe_load(real_file(INTERLAKEN).read_bytes())


def test_interlaken_values() -> None:
    calib = read_calibration(real_file(INTERLAKEN))
    cam0 = calib.event_raw
    assert cam0.name == "cam0" and cam0.camera_type == "event" and cam0.location == "left"
    assert not cam0.is_rectified
    assert cam0.camera_matrix == (555.6627242364661, 555.8306341927942, 342.5725306057865, 215.26831427862848)
    fx, fy, cx, cy = cam0.camera_matrix
    np.testing.assert_array_equal(cam0.K, [[fx, 0, cx], [0, fy, cy], [0, 0, 1]])
    assert cam0.K.dtype == np.float64
    k1_k2_p1_p2 = [-0.09094341408134071, 0.18339771556281387, -0.0006982341741678465, 0.00041396758898911876]
    np.testing.assert_array_equal(cam0.distortion, k1_k2_p1_p2)
    assert cam0.T_cn_cnm1 is None
    assert (cam0.width, cam0.height) == (640, 480)
    assert (calib.rgb_raw.width, calib.rgb_raw.height) == (1440, 1080)
    assert calib.rgb_rect.resolution == (1440, 1080) and calib.event_rect.resolution == (640, 480)
    assert calib.event_rect.distortion is None and calib.event_rect.is_rectified
    assert calib.event_rect.K[0, 0] == calib.event_rect.K[1, 1] == 569.7632987676102
    assert calib.cameras["cam3"].camera_type == "event" and calib.cameras["cam3"].location == "right"
    assert calib.cameras["cam2"].camera_type == "frame" and calib.cameras["cam2"].location == "right"
    assert calib.T_10[0, 3] == pytest.approx(-0.0441, abs=1e-4)  # cam1 sits 4.4 cm from cam0
    np.testing.assert_array_equal(calib.rgb_raw.T_cn_cnm1, calib.T_10)
    np.testing.assert_array_equal(calib.R_10, calib.T_10[:3, :3])
    assert calib.Q_03[2, 3] == 569.7632987676102 and calib.Q_12[3, 2] == pytest.approx(1.9625989469856626)
    assert np.signbit(calib.Q_03[3, 3])  # DSEC writes -0.0; it must survive


@pytest.mark.parametrize("path", REAL_FILES)
def test_real_structure(path: Path) -> None:
    calib = read_calibration(real_file(path))
    assert list(calib.cameras) == list(CAMERA_NAMES)
    for name, cam in calib.cameras.items():
        assert cam.name == name and cam.is_rectified == name.startswith("camRect")
        assert cam.resolution == ((640, 480) if cam.camera_type == "event" else (1440, 1080))
        assert (cam.T_cn_cnm1 is not None) == (name in ("cam1", "cam2", "cam3"))
    for R in [*calib.R_rect.values(), calib.R_10, calib.T_21[:3, :3], calib.T_32[:3, :3]]:
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-9)
    assert calib.R_rect0 is calib.R_rect["R_rect0"] and calib.R_rect1 is calib.R_rect["R_rect1"]
    for T in (calib.T_10, calib.T_21, calib.T_32):
        np.testing.assert_array_equal(T[3], [0, 0, 0, 1])
    assert calib.T_21[0, 3] == pytest.approx(-0.51, abs=0.01)  # the RGB stereo baseline


def test_zurich_differs() -> None:
    zurich = read_calibration(real_file(ZURICH))
    assert zurich.event_raw.camera_matrix[0] == 556.7176612320709
    assert zurich.event_raw.distortion[3] == 6.716111923650996e-05


@pytest.mark.parametrize("path", REAL_FILES)
def test_real_file_round_trips_byte_for_byte(path: Path, tmp_path: Path) -> None:
    out = tmp_path / "cam_to_cam.yaml"
    write_calibration(read_calibration(real_file(path)), out)
    assert out.read_bytes() == path.read_bytes()
    assert not (tmp_path / "cam_to_cam.yaml.tmp").exists()


def test_dict_round_trip() -> None:
    d = real_dict()
    calib = calibration_from_dict(d)
    assert isinstance(calib, Calibration)
    assert calibration_to_dict(calib) == d
    assert list(calibration_to_dict(calib)["intrinsics"]["cam1"]) == list(d["intrinsics"]["cam1"])
    assert calibration_to_dict(calibration_from_dict(calibration_to_dict(calib))) == d


def test_write_overwrites_atomically(tmp_path: Path) -> None:
    out = tmp_path / "cam_to_cam.yaml"
    out.write_text("old")
    write_calibration(calibration_from_dict(real_dict()), out)
    assert out.read_bytes() == INTERLAKEN.read_bytes()
    assert [p.name for p in tmp_path.iterdir()] == ["cam_to_cam.yaml"]


def test_write_into_missing_folder(tmp_path: Path) -> None:
    out = tmp_path / "nope" / "cam_to_cam.yaml"
    with pytest.raises(DsecmodError, match="cannot write") as info:
        write_calibration(calibration_from_dict(real_dict()), out)
    assert str(out) in str(info.value)


def test_cam_to_lidar() -> None:
    T = read_cam_to_lidar(real_file(LIDAR))
    assert T.shape == (4, 4) and T.dtype == np.float64
    np.testing.assert_array_equal(T[:3, 3], [0.448, 0.255, -0.215])
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6)


def _mutated(edit: Any) -> dict[str, Any]:
    d = copy.deepcopy(real_dict())
    edit(d)
    return d


def _delete(*keys: str) -> Any:
    def edit(d: dict[str, Any]) -> None:
        for key in keys[:-1]:
            d = d[key]
        del d[keys[-1]]

    return edit


def _set(value: Any, *keys: str) -> Any:
    def edit(d: dict[str, Any]) -> None:
        for key in keys[:-1]:
            d = d[key]
        d[keys[-1]] = value

    return edit


BAD_DICTS = [
    pytest.param(_delete("intrinsics", "cam1", "camera_matrix"), "missing key intrinsics.cam1.camera_matrix", id="key"),
    pytest.param(_delete("intrinsics", "camRect2"), "missing key intrinsics.camRect2", id="camera"),
    pytest.param(_delete("extrinsics"), "missing key extrinsics", id="section"),
    pytest.param(_delete("disparity_to_depth", "cams_12"), "missing key disparity_to_depth.cams_12", id="Q"),
    pytest.param(_delete("intrinsics", "cam0", "distortion_coeffs"), "intrinsics.cam0.distortion_coeffs", id="dist"),
    pytest.param(_set([1.0, 2.0, 3.0], "intrinsics", "cam0", "camera_matrix"), "camera_matrix has shape", id="K-len"),
    pytest.param(_set([[1.0, 0.0], [0.0, 1.0]], "extrinsics", "T_10"), "extrinsics.T_10 has shape", id="T-shape"),
    pytest.param(_set([[1.0, 0.0, 0.0], [0.0, 1.0]], "extrinsics", "R_rect0"), "R_rect0 is not a 3x3", id="ragged"),
    pytest.param(_set(["a", "b", "c", "d"], "intrinsics", "cam1", "distortion_coeffs"), "is not a list", id="text"),
    pytest.param(_set([640], "intrinsics", "cam0", "resolution"), "intrinsics.cam0.resolution", id="res-len"),
    pytest.param(_set([640.5, 480], "intrinsics", "cam0", "resolution"), "intrinsics.cam0.resolution", id="res-float"),
    pytest.param(_set([0, 480], "intrinsics", "cam0", "resolution"), "positive integers", id="res-zero"),
    pytest.param(_set("equidistant", "intrinsics", "cam3", "distortion_model"), "unknown distortion model", id="model"),
    pytest.param(_set("omni", "intrinsics", "cam3", "camera_model"), "cam3.camera_model is 'omni'", id="camera_model"),
    pytest.param(_set("thermal", "intrinsics", "cam0", "camera_type"), "cam0: camera_type is 'thermal'", id="type"),
    pytest.param(_set("middle", "intrinsics", "cam0", "camera_location"), "camera_location is 'middle'", id="location"),
    pytest.param(_set("no", "intrinsics", "cam0", "is_rectified"), "is_rectified is 'no'", id="is_rectified"),
    pytest.param(_set(True, "intrinsics", "cam0", "is_rectified"), "intrinsics.cam0", id="rectified-with-distortion"),
    pytest.param(_set([1, 2], "intrinsics"), "intrinsics is not a mapping", id="not-mapping"),
]


@pytest.mark.parametrize(("edit", "message"), BAD_DICTS)
def test_bad_content_names_file_and_key(edit: Any, message: str, tmp_path: Path) -> None:
    path = tmp_path / "cam_to_cam.yaml"
    path.write_text(yaml.safe_dump(_mutated(edit), sort_keys=False))
    with pytest.raises(DsecmodError) as info:
        read_calibration(path)
    text = str(info.value)
    assert str(path) in text and message in text and "Fix:" in text


def test_nan_value(tmp_path: Path) -> None:
    d = real_dict()
    d["extrinsics"]["T_10"][0][0] = float("nan")
    with pytest.raises(DsecmodError, match="extrinsics.T_10 holds a non-finite value"):
        calibration_from_dict(d, tmp_path / "x.yaml")


def test_dict_error_without_path() -> None:
    with pytest.raises(DsecmodError, match="the top level is not a mapping") as info:
        calibration_from_dict([1, 2, 3])
    assert info.value.path is None


@pytest.mark.parametrize("reader", [read_calibration, read_cam_to_lidar])
def test_missing_file(reader: Any, tmp_path: Path) -> None:
    path = tmp_path / "absent.yaml"
    with pytest.raises(DsecmodError, match="file not found") as info:
        reader(path)
    assert str(path) in str(info.value) and info.value.fix


@pytest.mark.parametrize("reader", [read_calibration, read_cam_to_lidar])
@pytest.mark.parametrize("content", [b"intrinsics: [1, 2\n", b"a: b: c\n", b"key: \xff\xfe\n", b"\tkey: 1\n"])
def test_not_yaml(reader: Any, content: bytes, tmp_path: Path) -> None:
    path = tmp_path / "broken.yaml"
    path.write_bytes(content)
    with pytest.raises(DsecmodError, match="not valid YAML") as info:
        reader(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("reader", [read_calibration, read_cam_to_lidar])
def test_empty_file(reader: Any, tmp_path: Path) -> None:
    path = tmp_path / "empty.yaml"
    path.write_bytes(b"")
    with pytest.raises(DsecmodError, match=r"the top level is not a mapping of keys \(found nothing\)") as info:
        reader(path)
    assert str(path) in str(info.value)


def test_directory_instead_of_file(tmp_path: Path) -> None:
    with pytest.raises(DsecmodError, match="cannot read file") as info:
        read_calibration(tmp_path)
    assert str(tmp_path) in str(info.value)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("calibration_details: {}\n", "missing key T_lidar_camRect1"),
        ("T_lidar_camRect1: [[1.0, 0.0], [0.0, 1.0]]\n", "T_lidar_camRect1 has shape"),
    ],
)
def test_bad_cam_to_lidar(content: str, message: str, tmp_path: Path) -> None:
    path = tmp_path / "cam_to_lidar.yaml"
    path.write_text(content)
    with pytest.raises(DsecmodError, match=message) as info:
        read_cam_to_lidar(path)
    assert str(path) in str(info.value) and "cam_to_lidar.yaml from the DSEC download" in str(info.value)


def test_camera_rejects_bad_shapes() -> None:
    calib = calibration_from_dict(real_dict())
    cam = calib.event_raw
    with pytest.raises(ValueError, match="K has shape"):
        type(cam)(cam.name, cam.camera_type, cam.location, cam.is_rectified, np.eye(4), cam.resolution, cam.distortion)
    with pytest.raises(ValueError, match="cameras are"):
        Calibration({"cam0": cam}, calib.T_10, calib.T_21, calib.T_32, calib.R_rect, calib.Q_03, calib.Q_12)
