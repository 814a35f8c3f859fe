"""Pose2Sim calibration files (Calib.toml): read and write.

One table per camera (`[cam_01]`, ...) with `name`, `size` [w, h] px, `matrix` (K px),
`distortions` (OpenCV k1 k2 p1 p2, sometimes with k3), `rotation` (Rodrigues vector,
world to camera), `translation` (m) and `fisheye`; plus a `[metadata]` table.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from roofing_pipeline.atomic import write_text
from roofing_pipeline.cameras.rig import Camera, CameraRig
from roofing_pipeline.cameras.toml_io import (
    float_array,
    load_toml,
    make_camera,
    require,
    toml_matrix,
    toml_string,
    toml_value,
)
from roofing_pipeline.errors import CalibrationError

_NOT_CAMERAS = ("metadata",)


def pose2sim_tables(data: Mapping[str, Any]) -> dict[str, Mapping[str, Any]]:
    """{section: table} of the camera tables (everything but [metadata]) in file order."""
    return {
        key: table
        for key, table in data.items()
        if key not in _NOT_CAMERAS and isinstance(table, Mapping)
    }


def _rotation(value, path: Path, where: str) -> np.ndarray:
    array = float_array(value, path, where, "rotation")
    if array.shape == (3,):
        return Rotation.from_rotvec(array).as_matrix()
    if array.shape == (3, 3):  # some converters write the matrix itself
        return array
    raise CalibrationError(f"{path}: {where}: 'rotation' must be a Rodrigues vector or 3x3 matrix")


def _camera(path: Path, section: str, table: Mapping[str, Any]) -> Camera:
    where = f"camera {section!r}"
    if table.get("fisheye", False):
        raise CalibrationError(f"{path}: {where}: fisheye lenses are not supported")
    distortion = float_array(require(table, "distortions", path, where), path, where, "distortions")
    distortion = distortion.ravel()
    if distortion.shape not in ((4,), (5,)):
        raise CalibrationError(f"{path}: {where}: 'distortions' must hold k1 k2 p1 p2 [k3]")
    return make_camera(
        path,
        where,
        name=str(table.get("name", section)),
        image_size_px=require(table, "size", path, where),
        K_px=require(table, "matrix", path, where),
        distortion=np.concatenate([distortion, np.zeros(5 - len(distortion))]),
        R_cam_world=_rotation(require(table, "rotation", path, where), path, where),
        t_cam_world_m=require(table, "translation", path, where),
    )


def rig_from_pose2sim_data(data: Mapping[str, Any], path: Path) -> CameraRig:
    """Build the rig from a parsed Pose2Sim Calib.toml."""
    tables = pose2sim_tables(data)
    if not tables:
        raise CalibrationError(f"{path}: no camera tables ([cam_01], ...)")
    cameras = [_camera(path, section, table) for section, table in tables.items()]
    try:
        return CameraRig(tuple(cameras))
    except CalibrationError as exc:
        raise CalibrationError(f"{path}: {exc}") from None


def read_pose2sim(path: str | Path) -> CameraRig:
    """Read a Pose2Sim Calib.toml."""
    path = Path(path)
    return rig_from_pose2sim_data(load_toml(path), path)


def _section(camera: Camera) -> str:
    distortion = camera.distortion if camera.distortion[4] != 0.0 else camera.distortion[:4]
    return "\n".join(
        [
            f"[{toml_string(camera.name)}]",
            f"name = {toml_string(camera.name)}",
            f"size = {toml_value([float(v) for v in camera.image_size_px])}",
            f"matrix = {toml_matrix(camera.K_px)}",
            f"distortions = {toml_value(distortion)}",
            f"rotation = {toml_value(Rotation.from_matrix(camera.R_cam_world).as_rotvec())}",
            f"translation = {toml_value(camera.t_cam_world_m)}",
            "fisheye = false",
        ]
    )


def write_pose2sim(path: str | Path, rig: CameraRig) -> Path:
    """Write `rig` as a Pose2Sim Calib.toml (atomically); k3 is written only when non-zero."""
    path = Path(path)
    text = "".join(f"{_section(c)}\n\n" for c in rig)
    text += "[metadata]\nadjusted = false\nerror = 0.0\n"
    write_text(path, text)
    return path
