"""Our camera-rig TOML format (read and write) and the TOML helpers the other readers share.

The format is documented in docs/cameras.md: one `[[cameras]]` table per camera with
units in the key names. Floats are written with repr(), which reads back bit-identical.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from roofing_pipeline import toml_compat as tomllib
from roofing_pipeline.atomic import write_text
from roofing_pipeline.cameras.rig import Camera, CameraRig
from roofing_pipeline.errors import CalibrationError, InputFileError

FORMAT_NAME = "roofing-pipeline camera rig"
FORMAT_VERSION = 1

_HEADER = """\
# Camera rig written by roofing-pipeline; the format is described in docs/cameras.md.
# World to camera: x_cam = R_cam_world @ x_world + t_cam_world_m (metres).
# Camera axes as in OpenCV: x right, y down, z forward (optical axis).
# Pixels: (0, 0) is the centre of the top-left pixel; u right, v down.
"""


def load_toml(path: str | Path) -> dict[str, Any]:
    """Parse a TOML file; InputFileError when it is missing or not TOML."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise InputFileError(path, "no such file") from None
    except OSError as exc:
        raise InputFileError(path, f"cannot be read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputFileError(path, f"not valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise InputFileError(path, "not valid TOML (not UTF-8 text)") from None


def require(table: Mapping[str, Any], key: str, path: Path, where: str) -> Any:
    """table[key], or CalibrationError naming the file, the camera and the field."""
    if not isinstance(table, Mapping):
        raise CalibrationError(f"{path}: {where}: expected a table, got {type(table).__name__}")
    if key not in table:
        raise CalibrationError(f"{path}: {where}: missing field {key!r}")
    return table[key]


def float_array(value: Any, path: Path, where: str, field: str) -> np.ndarray:
    """`value` as a float64 array, or CalibrationError naming the file, camera and field."""
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CalibrationError(f"{path}: {where}: {field!r} is not numeric") from None


def make_camera(path: Path, where: str, **fields) -> Camera:
    """Camera(**fields), with validation errors prefixed by the file and camera."""
    try:
        return Camera(**fields)
    except CalibrationError as exc:
        raise CalibrationError(f"{path}: {where}: {exc}") from None


def toml_string(text: str) -> str:
    """A TOML basic string; JSON's escapes are a subset of TOML's."""
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def toml_value(value: Any) -> str:
    """Inline TOML for a bool, int, float, string or (nested) array / numpy array."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        if not np.isfinite(value):
            raise CalibrationError(f"cannot write non-finite value {value} to TOML")
        return repr(float(value))
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {type(value).__name__}")


def toml_matrix(rows: np.ndarray) -> str:
    """A 2-D array as a TOML array of arrays, one row per line."""
    lines = ",\n".join(f"    {toml_value(np.asarray(row, dtype=float))}" for row in rows)
    return f"[\n{lines},\n]"


def _camera_block(camera: Camera) -> str:
    centre = ", ".join(f"{v:.4f}" for v in camera.center_world_m)
    return "\n".join(
        [
            "[[cameras]]",
            f"name = {toml_string(camera.name)}",
            "# width, height",
            f"image_size_px = {toml_value(list(camera.image_size_px))}",
            "# [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]",
            f"K_px = {toml_matrix(camera.K_px)}",
            "# OpenCV model on normalised coordinates (x/z, y/z); dimensionless",
            f"distortion_k1_k2_p1_p2_k3 = {toml_value(camera.distortion)}",
            "# rotation taking world vectors into the camera frame",
            f"R_cam_world = {toml_matrix(camera.R_cam_world)}",
            f"# world origin in camera coordinates; camera centre in world: [{centre}] m",
            f"t_cam_world_m = {toml_value(camera.t_cam_world_m)}",
        ]
    )


def rig_to_toml(rig: CameraRig) -> str:
    """The text of our TOML format for `rig`."""
    head = f"{_HEADER}format = {toml_string(FORMAT_NAME)}\nversion = {FORMAT_VERSION}\n"
    return head + "".join(f"\n{_camera_block(c)}\n" for c in rig)


def write_rig_toml(path: str | Path, rig: CameraRig) -> Path:
    """Write `rig` in our TOML format, atomically; returns the path."""
    path = Path(path)
    write_text(path, rig_to_toml(rig))
    return path


def is_rig_toml(data: Mapping[str, Any]) -> bool:
    return data.get("format") == FORMAT_NAME


def rig_from_toml_data(data: Mapping[str, Any], path: Path) -> CameraRig:
    """Build the rig from parsed TOML of our format; CalibrationError names file and field."""
    if not is_rig_toml(data):
        raise CalibrationError(f"{path}: missing field 'format' = {FORMAT_NAME!r}")
    version = require(data, "version", path, "file")
    if version != FORMAT_VERSION:
        raise CalibrationError(f"{path}: format version {version!r} is not {FORMAT_VERSION}")
    tables = require(data, "cameras", path, "file")
    if not isinstance(tables, list) or not tables:
        raise CalibrationError(f"{path}: 'cameras' must be a non-empty array of tables")
    cameras = []
    for index, table in enumerate(tables):
        where = f"camera #{index + 1}"
        name = require(table, "name", path, where)
        where = f"camera {name!r}"
        cameras.append(
            make_camera(
                path,
                where,
                name=name,
                image_size_px=require(table, "image_size_px", path, where),
                K_px=require(table, "K_px", path, where),
                distortion=require(table, "distortion_k1_k2_p1_p2_k3", path, where),
                R_cam_world=require(table, "R_cam_world", path, where),
                t_cam_world_m=require(table, "t_cam_world_m", path, where),
            )
        )
    try:
        return CameraRig(tuple(cameras))
    except CalibrationError as exc:
        raise CalibrationError(f"{path}: {exc}") from None


def read_rig_toml(path: str | Path) -> CameraRig:
    """Read a rig written by write_rig_toml (or by hand in the same format)."""
    path = Path(path)
    return rig_from_toml_data(load_toml(path), path)
