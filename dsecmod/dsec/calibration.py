"""DSEC's camera calibration (`cam_to_cam.yaml`, `cam_to_lidar.yaml`): exact readers and a byte-exact writer.

The real `cam_to_cam.yaml` is exactly what `yaml.dump(d, sort_keys=False)` writes from a dict in DSEC's key
order, so `write_calibration(read_calibration(p), q)` reproduces `p` byte for byte. Every problem with a file is
one `DsecmodError` that names the file, the key path and the fix.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NoReturn

import numpy as np
import yaml
from numpy.typing import NDArray

from dsecmod.errors import DsecmodError
from dsecmod.files import read_input_bytes, write_bytes_atomic

CameraType = Literal["event", "frame"]
CameraLocation = Literal["left", "right"]

CAMERA_NAMES = ("cam0", "camRect0", "cam1", "camRect1", "cam2", "camRect2", "cam3", "camRect3")
R_RECT_NAMES = ("R_rect0", "R_rect1", "R_rect2", "R_rect3")
CAMERA_MODEL = "pinhole"
DISTORTION_MODEL = "radtan"

CAM_TO_CAM_FIX = "use the unmodified calibration/cam_to_cam.yaml from the DSEC download of this sequence"
CAM_TO_LIDAR_FIX = "use the unmodified calibration/cam_to_lidar.yaml from the DSEC download of this sequence"


@dataclass(frozen=True, eq=False)
class Camera:
    """One camera of `intrinsics`: a raw (distorted, radtan) or a rectified pinhole camera.

    K is the 3x3 intrinsic matrix built from DSEC's `camera_matrix` [fx, fy, cx, cy]; resolution is (w, h);
    distortion is [k1, k2, p1, p2] for raw cameras and None for rectified ones; T_cn_cnm1 (4x4, from the
    previous camera into this one) is present on cam1..cam3 only. eq=False: ndarray fields have no truth value.
    """

    name: str
    camera_type: CameraType
    location: CameraLocation
    is_rectified: bool
    K: NDArray[np.float64]
    resolution: tuple[int, int]
    distortion: NDArray[np.float64] | None = None
    T_cn_cnm1: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        if self.camera_type not in ("event", "frame"):
            raise ValueError(f"camera_type is {self.camera_type!r}, expected 'event' or 'frame'")
        if self.location not in ("left", "right"):
            raise ValueError(f"camera_location is {self.location!r}, expected 'left' or 'right'")
        if not isinstance(self.is_rectified, bool):
            raise ValueError(f"is_rectified is {self.is_rectified!r}, expected true or false")
        object.__setattr__(self, "K", _checked(self.K, (3, 3), "K"))
        if len(self.resolution) != 2 or not all(_is_int(v) and v > 0 for v in self.resolution):
            raise ValueError(f"resolution is {self.resolution!r}, expected two positive integers (w, h)")
        object.__setattr__(self, "resolution", (int(self.resolution[0]), int(self.resolution[1])))
        if self.is_rectified != (self.distortion is None):
            raise ValueError("a raw camera needs distortion coefficients and a rectified camera has none")
        if self.distortion is not None:
            object.__setattr__(self, "distortion", _checked(self.distortion, (4,), "distortion"))
        if self.T_cn_cnm1 is not None:
            if self.is_rectified:
                raise ValueError("a rectified camera has no T_cn_cnm1")
            object.__setattr__(self, "T_cn_cnm1", _checked(self.T_cn_cnm1, (4, 4), "T_cn_cnm1"))

    @property
    def width(self) -> int:
        return self.resolution[0]

    @property
    def height(self) -> int:
        return self.resolution[1]

    @property
    def camera_matrix(self) -> tuple[float, float, float, float]:
        """DSEC's [fx, fy, cx, cy]."""
        return float(self.K[0, 0]), float(self.K[1, 1]), float(self.K[0, 2]), float(self.K[1, 2])


@dataclass(frozen=True, eq=False)
class Calibration:
    """All of `cam_to_cam.yaml`.

    cameras: cam0..cam3 (raw) and camRect0..camRect3. T_XY (4x4) maps a point from camY into camX; R_rect["R_rectX"]
    (3x3) maps camX into camRectX; Q_03, Q_12 are the OpenCV disparity-to-depth matrices of `cams_03`, `cams_12`.
    """

    cameras: dict[str, Camera]
    T_10: NDArray[np.float64]
    T_21: NDArray[np.float64]
    T_32: NDArray[np.float64]
    R_rect: dict[str, NDArray[np.float64]]
    Q_03: NDArray[np.float64]
    Q_12: NDArray[np.float64]

    def __post_init__(self) -> None:
        if set(self.cameras) != set(CAMERA_NAMES):
            raise ValueError(f"cameras are {sorted(self.cameras)}, expected {list(CAMERA_NAMES)}")
        for name, camera in self.cameras.items():
            if camera.name != name or camera.is_rectified != name.startswith("camRect"):
                raise ValueError(f"cameras[{name!r}] holds camera {camera.name!r} (is_rectified={camera.is_rectified})")
        if set(self.R_rect) != set(R_RECT_NAMES):
            raise ValueError(f"R_rect keys are {sorted(self.R_rect)}, expected {list(R_RECT_NAMES)}")
        object.__setattr__(self, "R_rect", {k: _checked(self.R_rect[k], (3, 3), k) for k in R_RECT_NAMES})
        for field in ("T_10", "T_21", "T_32", "Q_03", "Q_12"):
            object.__setattr__(self, field, _checked(getattr(self, field), (4, 4), field))

    @property
    def event_raw(self) -> Camera:
        """cam0: the left event camera as the sensor sees it (distorted)."""
        return self.cameras["cam0"]

    @property
    def event_rect(self) -> Camera:
        return self.cameras["camRect0"]

    @property
    def rgb_raw(self) -> Camera:
        """cam1: the left RGB camera (distorted)."""
        return self.cameras["cam1"]

    @property
    def rgb_rect(self) -> Camera:
        return self.cameras["camRect1"]

    @property
    def R_rect0(self) -> NDArray[np.float64]:
        return self.R_rect["R_rect0"]

    @property
    def R_rect1(self) -> NDArray[np.float64]:
        return self.R_rect["R_rect1"]

    @property
    def R_10(self) -> NDArray[np.float64]:
        """Rotation part of T_10, which maps points from cam0 (left event) into cam1 (left RGB)."""
        return self.T_10[:3, :3]


def read_calibration(path: str | Path) -> Calibration:
    """Read a DSEC `cam_to_cam.yaml`."""
    path = Path(path)
    return calibration_from_dict(_load_yaml(path, CAM_TO_CAM_FIX), path)


def calibration_from_dict(d: Any, path: str | Path | None = None) -> Calibration:
    """Build a `Calibration` from the parsed YAML; `path` only names the source in error messages."""
    src = _Source(None if path is None else Path(path), CAM_TO_CAM_FIX)
    return Calibration(
        cameras={name: _camera_from_dict(src, d, name) for name in CAMERA_NAMES},
        T_10=src.floats(d, "extrinsics", "T_10", shape=(4, 4)),
        T_21=src.floats(d, "extrinsics", "T_21", shape=(4, 4)),
        T_32=src.floats(d, "extrinsics", "T_32", shape=(4, 4)),
        R_rect={k: src.floats(d, "extrinsics", k, shape=(3, 3)) for k in R_RECT_NAMES},
        Q_03=src.floats(d, "disparity_to_depth", "cams_03", shape=(4, 4)),
        Q_12=src.floats(d, "disparity_to_depth", "cams_12", shape=(4, 4)),
    )


def calibration_to_dict(calib: Calibration) -> dict[str, Any]:
    """The plain-Python dict, in DSEC's key order, that `yaml.dump(sort_keys=False)` writes as the real file."""
    return {
        "intrinsics": {name: _camera_to_dict(calib.cameras[name]) for name in CAMERA_NAMES},
        "extrinsics": {
            "T_10": calib.T_10.tolist(),
            "T_21": calib.T_21.tolist(),
            "T_32": calib.T_32.tolist(),
            **{k: calib.R_rect[k].tolist() for k in R_RECT_NAMES},
        },
        "disparity_to_depth": {"cams_03": calib.Q_03.tolist(), "cams_12": calib.Q_12.tolist()},
    }


def write_calibration(calib: Calibration, path: str | Path) -> None:
    """Write `calib` as DSEC writes `cam_to_cam.yaml` (byte for byte), atomically."""
    write_bytes_atomic(Path(path), yaml.safe_dump(calibration_to_dict(calib), sort_keys=False).encode("utf-8"))


def read_cam_to_lidar(path: str | Path) -> NDArray[np.float64]:
    """T_lidar_camRect1 (4x4) from a DSEC `cam_to_lidar.yaml`: maps a point from camRect1 into the lidar frame."""
    path = Path(path)
    d = _load_yaml(path, CAM_TO_LIDAR_FIX)
    return _Source(path, CAM_TO_LIDAR_FIX).floats(d, "T_lidar_camRect1", shape=(4, 4))


def _camera_from_dict(src: _Source, d: Any, name: str) -> Camera:
    keys = ("intrinsics", name)
    node = src.get(d, *keys)
    is_rectified = src.get(d, *keys, "is_rectified")
    if not isinstance(is_rectified, bool):
        src.error(f"intrinsics.{name}.is_rectified is {is_rectified!r}, expected true or false")
    model = src.get(d, *keys, "camera_model")
    if model != CAMERA_MODEL:
        src.error(f"intrinsics.{name}.camera_model is {model!r}; DSEC cameras are {CAMERA_MODEL!r}")
    fx, fy, cx, cy = src.floats(d, *keys, "camera_matrix", shape=(4,))
    width, height = src.ints(d, *keys, "resolution", n=2)
    distortion = None
    if not is_rectified or "distortion_coeffs" in node:
        distortion = src.floats(d, *keys, "distortion_coeffs", shape=(4,))
        distortion_model = src.get(d, *keys, "distortion_model")
        if distortion_model != DISTORTION_MODEL:
            src.error(
                f"unknown distortion model {distortion_model!r} at intrinsics.{name}.distortion_model; "
                f"DSEC uses {DISTORTION_MODEL!r} [k1, k2, p1, p2]"
            )
    try:
        return Camera(
            name=name,
            camera_type=src.get(d, *keys, "camera_type"),
            location=src.get(d, *keys, "camera_location"),
            is_rectified=is_rectified,
            K=np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]),
            resolution=(width, height),
            distortion=distortion,
            T_cn_cnm1=src.floats(d, *keys, "T_cn_cnm1", shape=(4, 4)) if "T_cn_cnm1" in node else None,
        )
    except ValueError as exc:
        src.error(f"intrinsics.{name}: {exc}")


def _camera_to_dict(camera: Camera) -> dict[str, Any]:
    """DSEC's key order: raw cameras put distortion and `resolution` before `camera_matrix`, rectified after."""
    d: dict[str, Any] = {
        "camera_type": camera.camera_type,
        "camera_location": camera.location,
        "is_rectified": camera.is_rectified,
    }
    if camera.T_cn_cnm1 is not None:
        d["T_cn_cnm1"] = camera.T_cn_cnm1.tolist()
    d["camera_model"] = CAMERA_MODEL
    if camera.distortion is None:
        d["camera_matrix"] = list(camera.camera_matrix)
        d["resolution"] = list(camera.resolution)
    else:
        d["distortion_coeffs"] = camera.distortion.tolist()
        d["distortion_model"] = DISTORTION_MODEL
        d["resolution"] = list(camera.resolution)
        d["camera_matrix"] = list(camera.camera_matrix)
    return d


@dataclass(frozen=True)
class _Source:
    """Where parsed YAML came from, so that every problem names the file, the key path and the fix."""

    path: Path | None
    fix: str

    def error(self, problem: str) -> NoReturn:
        raise DsecmodError(problem, self.path, self.fix)

    def get(self, d: Any, *keys: str) -> Any:
        node = d
        for i, key in enumerate(keys):
            if not isinstance(node, Mapping):
                where = ".".join(keys[:i]) or "the top level"
                found = "nothing" if node is None else type(node).__name__
                self.error(f"{where} is not a mapping of keys (found {found})")
            if key not in node:
                self.error(f"missing key {'.'.join(keys[: i + 1])}")
            node = node[key]
        return node

    def floats(self, d: Any, *keys: str, shape: tuple[int, ...]) -> NDArray[np.float64]:
        value = self.get(d, *keys)
        where = ".".join(keys)
        want = f"a list of {shape[0]} numbers" if len(shape) == 1 else f"a {shape[0]}x{shape[1]} matrix of numbers"
        try:
            a = np.array(value)
        except ValueError:  # ragged nested lists
            self.error(f"{where} is not {want}")
        if a.dtype.kind not in "iuf":
            self.error(f"{where} is not {want}")
        if a.shape != shape:
            self.error(f"{where} has shape {a.shape}, expected {want}")
        if not np.isfinite(a).all():
            self.error(f"{where} holds a non-finite value")
        return a.astype(np.float64)

    def ints(self, d: Any, *keys: str, n: int) -> list[int]:
        value = self.get(d, *keys)
        if not isinstance(value, list) or len(value) != n or not all(_is_int(v) for v in value):
            self.error(f"{'.'.join(keys)} is {value!r}, expected a list of {n} integers")
        return value


def _load_yaml(path: Path, fix: str) -> Any:
    data = read_input_bytes(path, fix)
    try:
        return yaml.safe_load(data)
    except yaml.YAMLError as exc:
        raise DsecmodError(f"not valid YAML ({' '.join(str(exc).split())})", path, fix) from None


def _checked(value: Any, shape: tuple[int, ...], name: str) -> NDArray[np.float64]:
    a = np.asarray(value, dtype=np.float64)
    if a.shape != shape:
        raise ValueError(f"{name} has shape {a.shape}, expected {shape}")
    return a


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)
