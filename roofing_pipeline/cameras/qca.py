"""Qualisys Track Manager calibrations (.qca, .qca.txt): read into a CameraRig.

A QTM calibration lists `<camera serial=... active=... viewrotation=...>` elements with:
- `transform` x, y, z (mm) and r11..r33: the camera's centre in the lab and the rotation whose
  rows are the camera's axes in the lab (lab to QTM camera), QTM's camera looking along its
  -z with y up. In OpenCV's camera axes (x right, y down, z forward) the world-to-camera
  rotation is diag(1, -1, -1) @ r, and t = -R @ centre. (Physics decides between the two
  readings of r: with its rows as the axes, every camera of the shared file looks at the
  capture volume; with its columns, none does: tests/test_cameras_qca.py.)
- `intrinsic`: focal lengths and principal point in the sensor's sub-pixel units (CU: here
  64 a pixel: sensorMax / the marker window's last pixel), radial k1..k3 and tangential p1, p2
  (`tangentalDistortion1/2`), which are coefficients of normalised image coordinates and
  carry no unit: they are taken as they are.
- `fov_video`: the video image's window on the sensor, in pixels, edges included: the image is
  (right - left + 1) x (bottom - top + 1), and its principal point is the sensor's less the
  window's top-left corner.
Inactive cameras are left out. A `viewrotation` other than 0 (a video turned on screen) is
refused: the file does not say which way QTM turns it.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from roofing_pipeline.cameras.rig import Camera, CameraRig
from roofing_pipeline.cameras.toml_io import make_camera
from roofing_pipeline.errors import CalibrationError, InputFileError

QCA_SUFFIXES = (".qca", ".qca.txt")
# QTM's camera looks along its -z with y up: OpenCV's camera axes are its x, -y, -z.
OPENCV_FROM_QTM = np.diag([1.0, -1.0, -1.0])
_WINDOW = ("left", "top", "right", "bottom")


def is_qca(path: Path) -> bool:
    return path.name.lower().endswith(QCA_SUFFIXES)


def _number(element: ET.Element, key: str, path: Path, where: str) -> float:
    text = element.get(key)
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise CalibrationError(
            f"{path}: {where}: {element.tag} {key} must be a number, got {text!r}"
        ) from None
    if not np.isfinite(value):
        raise CalibrationError(f"{path}: {where}: {element.tag} {key} is not finite")
    return value


def _child(camera: ET.Element, tag: str, path: Path, where: str) -> ET.Element:
    element = camera.find(tag)
    if element is None:
        raise CalibrationError(f"{path}: {where}: no <{tag}>")
    return element


def _window(camera: ET.Element, tag: str, path: Path, where: str) -> tuple[float, ...]:
    element = _child(camera, tag, path, where)
    left, top, right, bottom = (_number(element, k, path, where) for k in _WINDOW)
    if right <= left or bottom <= top:
        raise CalibrationError(f"{path}: {where}: <{tag}> is an empty window")
    return left, top, right, bottom


def _units_per_pixel(intrinsic: ET.Element, camera: ET.Element, path: Path, where: str) -> float:
    """The sensor's sub-pixel units a pixel: its extent over the marker window's, both axes."""
    left, top, right, bottom = _window(camera, "fov_marker_max", path, where)
    u = (
        _number(intrinsic, "sensorMaxU", path, where)
        - _number(intrinsic, "sensorMinU", path, where)
    ) / (right - left)
    v = (
        _number(intrinsic, "sensorMaxV", path, where)
        - _number(intrinsic, "sensorMinV", path, where)
    ) / (bottom - top)
    if not (u > 0 and abs(u - v) <= 1e-6 * u):
        raise CalibrationError(
            f"{path}: {where}: sensor units per pixel differ along u and v ({u:g}, {v:g})"
        )
    return u


def _intrinsics(
    camera: ET.Element, path: Path, where: str
) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """(K px, OpenCV distortion, (width, height) px) of the camera's video image."""
    intrinsic = _child(camera, "intrinsic", path, where)
    scale = _units_per_pixel(intrinsic, camera, path, where)
    left, top, right, bottom = _window(camera, "fov_video", path, where)
    get = lambda key: _number(intrinsic, key, path, where)  # noqa: E731
    if get("skew") != 0.0:
        raise CalibrationError(
            f"{path}: {where}: a skewed sensor (skew {get('skew')}) is not supported"
        )
    K = np.array(
        [
            [get("focalLengthU") / scale, 0.0, get("centerPointU") / scale - left],
            [0.0, get("focalLengthV") / scale, get("centerPointV") / scale - top],
            [0.0, 0.0, 1.0],
        ]
    )
    distortion = np.array(
        [get("radialDistortion1"), get("radialDistortion2"), get("tangentalDistortion1"),
         get("tangentalDistortion2"), get("radialDistortion3")]
    )  # fmt: skip
    return K, distortion, (int(right - left + 1), int(bottom - top + 1))


def _pose(camera: ET.Element, path: Path, where: str) -> tuple[np.ndarray, np.ndarray]:
    """(R_cam_world, t_cam_world_m) in OpenCV's camera axes, lab metres."""
    transform = _child(camera, "transform", path, where)
    r = np.array([[_number(transform, f"r{i}{j}", path, where) for j in "123"] for i in "123"])
    centre_m = np.array([_number(transform, k, path, where) for k in "xyz"]) / 1000.0
    R = OPENCV_FROM_QTM @ r
    return R, -R @ centre_m


def _camera(element: ET.Element, path: Path) -> Camera:
    name = element.get("serial") or ""
    where = f"camera {name!r}"
    rotation = element.get("viewrotation", "0").strip() or "0"
    if rotation != "0":
        raise CalibrationError(
            f"{path}: {where}: viewrotation {rotation} is not supported (the file does not say "
            "which way QTM turns the video); export the calibration with viewrotation 0"
        )
    K, distortion, size = _intrinsics(element, path, where)
    R, t = _pose(element, path, where)
    return make_camera(
        path, where, name=name, image_size_px=size, K_px=K, distortion=distortion,
        R_cam_world=R, t_cam_world_m=t,
    )  # fmt: skip


def read_qca(path: str | Path) -> CameraRig:
    """The active cameras of a QTM calibration (see module docstring), in file order."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise InputFileError(path, "no such file") from None
    except ET.ParseError as exc:
        raise InputFileError(path, f"not a readable QTM calibration ({exc})") from None
    if root.tag != "calibration":
        raise InputFileError(path, f"not a QTM calibration (root element <{root.tag}>)")
    cameras = [
        _camera(c, path) for c in root.findall("cameras/camera") if c.get("active", "1") != "0"
    ]
    if not cameras:
        raise CalibrationError(f"{path}: no active camera")
    try:
        return CameraRig(tuple(cameras))
    except CalibrationError as exc:
        raise CalibrationError(f"{path}: {exc}") from None
