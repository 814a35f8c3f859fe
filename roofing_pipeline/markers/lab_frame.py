"""The lab's up axis: marker files from Y-up labs turned into the pipeline's Z-up lab frame.

The pipeline's lab frame is VICON's: Z up, X as the file's X. TRC files written by OpenSim
(and most OpenSim pipelines) are Y up, X forward, Z right: such data are rotated at read time
by R_lab_file = [[1, 0, 0], [0, 0, -1], [0, 1, 0]] (x, y, z) -> (x, -z, y), which keeps X and
makes the file's Y the lab's Z; the rotation is recorded (metadata, ik.h5 attribute
`R_lab_file`) and applied to camera extrinsics of the same lab (cameras.md).

The up axis comes from, in order: the setting (`--lab-up`, `lab_up` in a session file), the
file's declaration (C3D POINT:Y_SCREEN, the axis shown bottom-to-top on screen: "+Z" or "+Y";
TRC declares none), else Z here; `scale` and `ik` then check it against the markers and find
it from them when nothing else gives it (markers.up_axis).
"""

from __future__ import annotations

import warnings

import numpy as np

from roofing_pipeline.errors import ConfigError

LAB_UP_AXES = ("Z", "Y")
DEFAULT_LAB_UP = "Z"
# v_lab = R_LAB_FILE[up] @ v_file (the pipeline lab: Z up)
R_LAB_FILE = {
    "Z": np.eye(3),
    "Y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
}


def lab_up_setting(value, *, where: str) -> str | None:
    """A lab-up setting checked: "Z", "Y" (any case) or None (from the file, else Z);
    `where` names the field in the error."""
    if value is None:
        return None
    text = str(value).strip().upper()
    if text not in LAB_UP_AXES:
        raise ConfigError(f"{where} must be one of {', '.join(LAB_UP_AXES)}, got {value!r}")
    return text


def declared_up(y_screen: str, *, source: str) -> str:
    """The up axis a C3D POINT:Y_SCREEN value declares ("Z", "Y"), "" when it declares none
    we read (warning for an axis other than +Z or +Y, which is then not trusted)."""
    text = y_screen.strip().upper()
    if not text:
        return ""
    axis = text.lstrip("+")
    if axis in LAB_UP_AXES:
        return axis
    warnings.warn(
        f"{source}: POINT:Y_SCREEN {y_screen!r} is not an up axis read here (+Z or +Y); "
        f"taking {DEFAULT_LAB_UP} up unless --lab-up / lab_up says otherwise",
        stacklevel=3,
    )
    return ""


def resolve_lab_up(setting: str | None, declared: str, *, source: str) -> tuple[str, str]:
    """(up axis, where it came from: "setting", "file" or "default"); a setting that
    contradicts the file's declaration wins, with a warning."""
    setting = lab_up_setting(setting, where="lab_up")
    if setting is not None:
        if declared and declared != setting:
            warnings.warn(
                f"{source}: the file declares {declared} up (POINT:Y_SCREEN) but lab_up is "
                f"{setting}; using {setting}",
                stacklevel=3,
            )
        return setting, "setting"
    if declared:
        return declared, "file"
    return DEFAULT_LAB_UP, "default"


def to_lab(positions_m: np.ndarray, up: str) -> np.ndarray:
    """(..., 3) positions of a file whose up axis is `up`, in the pipeline's lab (Z up)."""
    if up == DEFAULT_LAB_UP:
        return positions_m
    return positions_m @ R_LAB_FILE[up].T


def to_file(positions_m: np.ndarray, up: str) -> np.ndarray:
    """The inverse of to_lab: (..., 3) lab positions back in the file's axes."""
    if up == DEFAULT_LAB_UP:
        return positions_m
    return positions_m @ R_LAB_FILE[up]
