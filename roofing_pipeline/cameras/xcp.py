"""Vicon .xcp calibration files (XML): read the video cameras, write synthetic rigs.

Mapping (see docs/cameras.md for the sources of each choice):
- name: NAME, or DEVICEID when NAME is empty (Nexus leaves NAME empty for video cameras).
- image size: SENSOR_SIZE "width height" px.
- K: fx = FOCAL_LENGTH px, fy = FOCAL_LENGTH / PIXEL_ASPECT_RATIO, (cx, cy) = PRINCIPAL_POINT.
- pose: ORIENTATION "x y z w" (scalar last) is the world-to-camera rotation,
  POSITION "x y z" is the camera centre in world mm; t = -R POSITION / 1000.
- lens: VICON_RADIAL2 "Vicon3Parameter cx cy w1 w2 w3" (or the older VICON_RADIAL "w1 w2"),
  converted to OpenCV coefficients by roofing_pipeline.cameras.vicon_lens.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from roofing_pipeline.atomic import atomic_path
from roofing_pipeline.cameras.rig import Camera, CameraRig
from roofing_pipeline.cameras.toml_io import make_camera
from roofing_pipeline.cameras.vicon_lens import fit_opencv_to_vicon, vicon_radial_for_opencv
from roofing_pipeline.errors import CalibrationError, InputFileError

_MM_PER_M = 1000.0
DEFAULT_TYPES = ("video",)


def _parse(path: Path, camera: str, field: str, text: str, count: int) -> np.ndarray:
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        raise CalibrationError(
            f"{path}: camera {camera!r}: {field} is not numeric: {text!r}"
        ) from None
    if len(values) != count or not np.isfinite(values).all():
        raise CalibrationError(f"{path}: camera {camera!r}: {field} must be {count} finite numbers")
    return values


def _numbers(
    path: Path, camera: str, element: ET.Element, field: str, count: int, default=None
) -> np.ndarray:
    text = element.get(field)
    if text is None:
        if default is not None:
            return np.array(default, dtype=np.float64)
        raise CalibrationError(f"{path}: camera {camera!r}: missing field {field}")
    return _parse(path, camera, field, text, count)


def _radial(path: Path, name: str, keyframe: ET.Element, pp: np.ndarray):
    """(centre px, (w1, w2, w3)) from VICON_RADIAL2, else VICON_RADIAL about the principal point."""
    text = keyframe.get("VICON_RADIAL2")
    if text is not None:
        model, _, rest = text.strip().partition(" ")
        if model != "Vicon3Parameter":
            raise CalibrationError(f"{path}: camera {name!r}: unsupported lens model {model!r}")
        values = _parse(path, name, "VICON_RADIAL2", rest, 5)
        return values[:2], values[2:]
    if keyframe.get("VICON_RADIAL") is None:
        raise CalibrationError(
            f"{path}: camera {name!r}: missing field VICON_RADIAL2 (or VICON_RADIAL)"
        )
    w1, w2 = _numbers(path, name, keyframe, "VICON_RADIAL", 2)
    return pp, np.array([w1, w2, 0.0])


def _keyframe(path: Path, name: str, element: ET.Element) -> ET.Element:
    keyframes = element.findall("KeyFrames/KeyFrame")
    if not keyframes:
        raise CalibrationError(f"{path}: camera {name!r}: missing field KeyFrames/KeyFrame")
    if len(keyframes) > 1:
        raise CalibrationError(
            f"{path}: camera {name!r}: moving cameras (several KeyFrames) are not supported"
        )
    return keyframes[0]


def _camera(path: Path, element: ET.Element, max_error_px: float) -> Camera:
    name = _camera_name(element)
    if not name:
        raise CalibrationError(f"{path}: a camera has neither NAME nor DEVICEID")
    keyframe = _keyframe(path, name, element)
    width, height = _numbers(path, name, element, "SENSOR_SIZE", 2)
    aspect = _numbers(path, name, element, "PIXEL_ASPECT_RATIO", 1, default=[1.0])[0]
    # Neither appears with a non-neutral value in the files we know; refuse rather than guess.
    for source, field, neutral in (
        (element, "SKEW", 0.0),
        (keyframe, "PIXEL_ASPECT_RATIO_CORRECTION", 1.0),
    ):
        value = _numbers(path, name, source, field, 1, default=[neutral])[0]
        if value != neutral:
            raise CalibrationError(
                f"{path}: camera {name!r}: {field} {value:g} is not supported (only {neutral:g})"
            )
    f = _numbers(path, name, keyframe, "FOCAL_LENGTH", 1)[0]
    pp = _numbers(path, name, keyframe, "PRINCIPAL_POINT", 2)
    q = _numbers(path, name, keyframe, "ORIENTATION", 4)
    position_mm = _numbers(path, name, keyframe, "POSITION", 3)
    if aspect <= 0 or f <= 0:
        raise CalibrationError(
            f"{path}: camera {name!r}: FOCAL_LENGTH and PIXEL_ASPECT_RATIO must be > 0"
        )
    if abs(np.linalg.norm(q) - 1.0) > 1e-3:
        raise CalibrationError(f"{path}: camera {name!r}: ORIENTATION is not a unit quaternion")
    K = np.array([[f, 0.0, pp[0]], [0.0, f / aspect, pp[1]], [0.0, 0.0, 1.0]])
    size = (round(width), round(height))
    centre, radial = _radial(path, name, keyframe, pp)
    fit = fit_opencv_to_vicon(image_size_px=size, K_px=K, centre_px=centre, radial=radial)
    if fit.max_error_px > max_error_px:
        raise CalibrationError(
            f"{path}: camera {name!r}: OpenCV's lens model matches Vicon's only within "
            f"{fit.max_error_px:.3g} px (limit {max_error_px:g} px)"
        )
    R = Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()
    return make_camera(
        path,
        f"camera {name!r}",
        name=name,
        image_size_px=size,
        K_px=K,
        distortion=fit.distortion,
        R_cam_world=R,
        t_cam_world_m=-R @ position_mm / _MM_PER_M,
    )


def _selected(element: ET.Element, types: Sequence[str], names: Sequence[str] | None) -> bool:
    if names is not None:
        return bool({element.get("NAME"), element.get("DEVICEID")} & set(names))
    kind = (element.get("TYPE") or "").lower()
    return any(t.lower() in kind for t in types)


def _root(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except FileNotFoundError:
        raise InputFileError(path, "no such file") from None
    except (OSError, ET.ParseError) as exc:
        raise InputFileError(path, f"not a readable XML calibration ({exc})") from None


def _camera_name(element: ET.Element) -> str:
    return element.get("NAME") or element.get("DEVICEID") or ""


def read_xcp_device_ids(
    path: str | Path, *, types: Sequence[str] = DEFAULT_TYPES
) -> dict[str, str]:
    """{camera name: DEVICEID} of the cameras read_xcp reads with these `types` (a camera
    without DEVICEID left out): Nexus names a trial's videos NAME.<DEVICEID>.avi."""
    path = Path(path)
    cameras = [e for e in _root(path).iter("Camera") if _selected(e, types, None)]
    return {_camera_name(e): e.get("DEVICEID", "") for e in cameras if e.get("DEVICEID")}


def read_xcp(
    path: str | Path,
    *,
    types: Sequence[str] = DEFAULT_TYPES,
    names: Sequence[str] | None = None,
    max_conversion_error_px: float = 1.0,
) -> CameraRig:
    """The cameras of a Vicon .xcp file, in file order, as a CameraRig.

    types: keep cameras whose TYPE contains one of these (case-insensitive); the default keeps
        video cameras ("VideoInputDevice:...", "VideoFile") and drops the optical ones.
    names: if given, keep exactly the cameras whose NAME or DEVICEID is listed (types ignored).
    max_conversion_error_px: refuse a lens whose OpenCV approximation errs by more (see
        vicon_lens).
    """
    path = Path(path)
    elements = [e for e in _root(path).iter("Camera") if _selected(e, types, names)]
    if not elements:
        wanted = f"named {', '.join(names)}" if names is not None else f"of type {', '.join(types)}"
        raise CalibrationError(f"{path}: no camera {wanted}")
    if names is not None:
        found = {e.get("NAME") for e in elements} | {e.get("DEVICEID") for e in elements}
        missing = sorted(set(names) - found)
        if missing:
            raise CalibrationError(f"{path}: no camera named {', '.join(missing)}")
    cameras = [_camera(path, e, max_conversion_error_px) for e in elements]
    return CameraRig(tuple(cameras))


def _fmt(values) -> str:
    # repr() of a float is the shortest string that reads back to the same double.
    return " ".join(repr(float(v)) for v in np.atleast_1d(values))


def _camera_element(camera: Camera, index: int, camera_type: str, device_id: str) -> ET.Element:
    K = camera.K_px
    radial = vicon_radial_for_opencv(
        image_size_px=camera.image_size_px, K_px=K, distortion=camera.distortion
    )
    element = ET.Element(
        "Camera",
        {
            "ACTIVE_THRESHOLD": "1",
            "DEVICEID": device_id,
            "DISPLAY_TYPE": camera_type,
            "ISDV": "1",
            "NAME": camera.name,
            "PIXEL_ASPECT_RATIO": repr(float(K[0, 0] / K[1, 1])),
            "SENSOR": "",
            "SENSOR_SIZE": f"{camera.width_px} {camera.height_px}",
            "SKEW": "0",
            "SYSTEM": "DV",
            "TYPE": camera_type,
            "USERID": str(index + 1),
        },
    )
    ET.SubElement(element, "ControlFrames")
    keyframes = ET.SubElement(element, "KeyFrames")
    quaternion = Rotation.from_matrix(camera.R_cam_world).as_quat()
    ET.SubElement(
        keyframes,
        "KeyFrame",
        {
            "FOCAL_LENGTH": repr(float(K[0, 0])),
            "FRAME": "0",
            "IMAGE_ERROR": "0",
            "ORIENTATION": _fmt(quaternion),
            "PIXEL_ASPECT_RATIO_CORRECTION": "1",
            "POSITION": _fmt(camera.center_world_m * _MM_PER_M),
            "PRINCIPAL_POINT": _fmt(K[:2, 2]),
            "VICON_RADIAL2": "Vicon3Parameter " + _fmt(np.concatenate([K[:2, 2], radial])),
            "WORLD_ERROR": "0",
        },
    )
    return element


def write_xcp(
    path: str | Path,
    rig: CameraRig,
    *,
    camera_type: str = "VideoInputDevice:roofing-pipeline synthetic",
    device_ids: Sequence[str] | None = None,
) -> Path:
    """Write `rig` as a Vicon .xcp (atomically); returns the path.

    For tests and synthetic sessions: every camera becomes a video camera of `camera_type`,
    NAME is the camera name, USERID its 1-based index and DEVICEID `device_ids` (one per
    camera, in rig order; default the 1-based index). The lens is written as the Vicon radial
    model that read_xcp converts back to the same OpenCV coefficients; cameras with
    tangential distortion cannot be written (CalibrationError).
    """
    path = Path(path)
    ids = [str(i + 1) for i in range(len(rig))] if device_ids is None else list(device_ids)
    if len(ids) != len(rig) or len(set(ids)) != len(ids):
        raise CalibrationError(f"{path}: need {len(rig)} distinct device ids, got {ids}")
    root = ET.Element("Cameras", {"SOURCE": "roofing-pipeline", "VERSION": "2.0"})
    for index, camera in enumerate(rig):
        root.append(_camera_element(camera, index, camera_type, ids[index]))
    ET.indent(root)
    with atomic_path(path) as tmp:
        ET.ElementTree(root).write(tmp, encoding="UTF-8", xml_declaration=True)
    return path
