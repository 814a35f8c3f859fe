"""Read any supported calibration file into a CameraRig; write ours or .xcp by suffix.

.xcp is Vicon's; a .toml is recognised by content: our format (a `format` key), caliscope
(`[cameras.N]` tables, or `[cam_N]` tables with a 3x3 `rotation` and no `name`),
else Pose2Sim (tables with `name`, `fisheye` or a Rodrigues `rotation`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from roofing_pipeline.cameras.caliscope import rig_from_caliscope_data
from roofing_pipeline.cameras.pose2sim import pose2sim_tables, rig_from_pose2sim_data
from roofing_pipeline.cameras.qca import is_qca, read_qca
from roofing_pipeline.cameras.rig import CameraRig
from roofing_pipeline.cameras.toml_io import (
    is_rig_toml,
    load_toml,
    rig_from_toml_data,
    write_rig_toml,
)
from roofing_pipeline.cameras.xcp import read_xcp, read_xcp_device_ids, write_xcp
from roofing_pipeline.errors import CalibrationError, InputFileError


def toml_flavour(data: Mapping[str, Any]) -> str:
    """ "roofing", "caliscope" or "pose2sim" for parsed TOML; CalibrationError if none fits."""
    if is_rig_toml(data):
        return "roofing"
    if isinstance(data.get("cameras"), Mapping):
        return "caliscope"
    for table in pose2sim_tables(data).values():
        if "rotation" not in table:
            continue
        # Pose2Sim tables carry `name` and `fisheye`; caliscope's [cam_N] a 3x3 matrix.
        if "name" in table or "fisheye" in table or np.shape(table["rotation"]) == (3,):
            return "pose2sim"
        return "caliscope"
    raise CalibrationError("not a camera calibration (no camera table with a 'rotation' field)")


def read_rig(path: str | Path, **xcp_options) -> CameraRig:
    """The rig in `path`, whatever the supported format; xcp_options go to read_xcp."""
    path = Path(path)
    if path.suffix.lower() == ".xcp":
        return read_xcp(path, **xcp_options)
    if is_qca(path):
        return read_qca(path)
    if path.suffix.lower() != ".toml":
        raise InputFileError(
            path, "unknown calibration format (expected .xcp, .toml, .qca or .qca.txt)"
        )
    data = load_toml(path)
    try:
        flavour = toml_flavour(data)
    except CalibrationError as exc:
        raise CalibrationError(f"{path}: {exc}") from None
    if flavour == "roofing":
        return rig_from_toml_data(data, path)
    if flavour == "caliscope":
        return rig_from_caliscope_data(data, path)
    return rig_from_pose2sim_data(data, path)


def camera_keys(path: str | Path, rig: CameraRig) -> dict[str, dict[str, str]]:
    """{camera name: {a name a video file may give it: what that name is}}: a camera's name
    (in a QTM calibration its serial number), and in a Vicon .xcp its DEVICEID (Nexus names a
    trial's videos NAME.<DEVICEID>.avi; it leaves NAME empty, so the name is often the ID)."""
    path = Path(path)
    ids = read_xcp_device_ids(path) if path.suffix.lower() == ".xcp" else {}
    own = "serial number" if is_qca(path) else "name"
    keys: dict[str, dict[str, str]] = {}
    for camera in rig:
        device = ids.get(camera.name)
        keys[camera.name] = {device: "device ID"} if device else {}
        keys[camera.name].setdefault(camera.name, own)
    return keys


def write_rig(path: str | Path, rig: CameraRig) -> Path:
    """Write `rig` atomically: .xcp as Vicon XML, .toml in our format."""
    path = Path(path)
    if path.suffix.lower() == ".xcp":
        return write_xcp(path, rig)
    if path.suffix.lower() == ".toml":
        return write_rig_toml(path, rig)
    raise InputFileError(path, "unknown calibration format (expected .xcp or .toml)")
