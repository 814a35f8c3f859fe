"""C3D input and output through ezc3d, with the checks ezc3d does not make.

ezc3d hangs on a file cut inside its parameter section and silently returns fewer frames for a
file cut inside its data, so the header is read here first and the frame count checked after.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from roofing_pipeline.atomic import atomic_path
from roofing_pipeline.errors import InputFileError, MarkerError
from roofing_pipeline.markers.lab_frame import declared_up
from roofing_pipeline.markers.labels import MODEL_OUTPUT_GROUPS, RAISE, select_markers
from roofing_pipeline.markers.trajectories import MarkerTrajectories, TrajectoryMetadata
from roofing_pipeline.markers.units import metres_per_unit

C3D_KEY_BYTE = 0x50  # second byte of every C3D file
_BLOCK = 512
_PROCESSORS = {84: "<", 85: "<", 86: ">"}  # Intel, DEC (little-endian words), MIPS
_SATURATED_FRAME = 65535  # header frame fields are 16-bit; longer files rely on parameters


@dataclass(frozen=True)
class C3dHeader:
    """The header fields checked before ezc3d opens the file; frames as stored (1-based)."""

    n_points: int
    first_frame: int
    last_frame: int
    data_start_block: int


def read_c3d_header(path: str | Path) -> C3dHeader:
    """Read and sanity-check the C3D header and parameter-section extent of `path`."""
    path = Path(path)
    try:
        size = path.stat().st_size
        with path.open("rb") as f:
            head = f.read(_BLOCK)
            if size == 0:
                raise InputFileError(path, "empty file (0 bytes)")
            if len(head) < 2 or head[1] != C3D_KEY_BYTE:
                raise InputFileError(path, "not a C3D file (byte 2 is not 0x50)")
            if len(head) < _BLOCK:
                raise InputFileError(path, f"truncated C3D: {size} bytes, header needs 512")
            param_start = (head[0] - 1) * _BLOCK
            f.seek(max(param_start, 0))
            param_head = f.read(4)
    except OSError as exc:
        raise InputFileError(path, f"cannot read: {exc.strerror or exc}") from exc
    if head[0] < 2 or len(param_head) < 4:
        raise InputFileError(path, "truncated or corrupt C3D: no parameter section")
    endian = _PROCESSORS.get(param_head[3])
    if endian is None:
        raise InputFileError(path, f"not a C3D file (unknown processor type {param_head[3]})")
    n_points, _, first, last = struct.unpack(endian + "4H", head[2:10])
    (data_start,) = struct.unpack(endian + "H", head[16:18])
    needed = max(param_start + param_head[2] * _BLOCK, (data_start - 1) * _BLOCK)
    if size < needed:
        raise InputFileError(
            path, f"truncated C3D: {size} bytes, header and parameters need {needed}"
        )
    return C3dHeader(n_points, first, last, data_start)


def _open_ezc3d(path: Path):
    import ezc3d

    try:
        return ezc3d.c3d(str(path))
    except Exception as exc:  # SWIG raises OSError, RuntimeError or others from C++
        problem = str(exc).replace(": iostream error", "").strip() or type(exc).__name__
        raise InputFileError(path, f"ezc3d cannot read it: {problem}") from exc


def _param(group: dict, name: str) -> list:
    """A parameter's value as a list, [] when absent."""
    if name not in group:
        return []
    value = group[name]["value"]
    return list(np.ravel(value)) if isinstance(value, np.ndarray) else list(value)


def _merged(group: dict, name: str) -> list[str]:
    """LABELS followed by LABELS2, LABELS3, ... (files with more than 255 points)."""
    values = [str(x) for x in _param(group, name)]
    i = 2
    while f"{name}{i}" in group:
        values += [str(x) for x in _param(group, f"{name}{i}")]
        i += 1
    return values


def _manufacturer(params) -> str:
    if "MANUFACTURER" not in params:
        return ""
    group = params["MANUFACTURER"]
    parts = [str(x).strip() for key in ("SOFTWARE", "VERSION_LABEL") for x in _param(group, key)]
    if not any(parts):
        parts = [str(x).strip() for x in _param(group, "COMPANY")]
    return " ".join(p for p in parts if p)


def _expected_frames(header: C3dHeader, params) -> int | None:
    """Frames the file claims to hold, or None when the header is saturated and no TRIAL says."""
    if header.last_frame < _SATURATED_FRAME:
        return header.last_frame - header.first_frame + 1
    trial = params.get("TRIAL", {})
    start, end = _param(trial, "ACTUAL_START_FIELD"), _param(trial, "ACTUAL_END_FIELD")
    if len(start) == 2 and len(end) == 2:
        # Each field is two 16-bit words: low word, high word.
        first = int(start[0]) + 65536 * int(start[1])
        last = int(end[0]) + 65536 * int(end[1])
        return last - first + 1
    return None


def _check_points(path: Path, shape: tuple, n_labels: int, expected: int | None) -> None:
    """Errors for a file without points or frames, or holding fewer frames than it says."""
    _, n_points, n_frames = shape
    if n_points == 0:
        raise InputFileError(path, "no marker points in the file (POINT:USED is 0)")
    if n_labels != n_points:
        raise InputFileError(path, f"{n_labels} POINT:LABELS for {n_points} points in the data")
    if n_frames == 0:
        raise InputFileError(path, "no frames in the file")
    if expected is not None and n_frames < expected:
        raise InputFileError(
            path, f"truncated C3D: header gives {expected} frames, data holds {n_frames}"
        )


@dataclass(frozen=True)
class C3dPoints:
    """A C3D file opened and checked as the marker reader checks it: its header, the ezc3d
    object and its POINT group (the marker reader and the Nexus-output reader share it)."""

    path: Path
    header: C3dHeader
    c3d: Any
    point: dict

    def param(self, name: str) -> list:
        """A POINT parameter's value as a list, [] when absent."""
        return _param(self.point, name)

    def labels(self, name: str = "LABELS") -> list[str]:
        """POINT:LABELS (or another label list, e.g. ANGLES), continuations merged."""
        return _merged(self.point, name)

    def metres_per_unit(self) -> float:
        """Metres per stored unit, from POINT:UNITS (InputFileError when unknown)."""
        units = self.param("UNITS")
        return metres_per_unit(self.path, str(units[0]) if units else None, where="POINT:UNITS")

    def rate_hz(self) -> float:
        rate = self.param("RATE")
        return float(rate[0]) if rate else float(self.c3d["header"]["points"]["frame_rate"])

    def points(self, columns, *, scale: float = 1.0) -> np.ndarray:
        """(frames, len(columns), 3) times `scale`, NaN where missing (residual < 0, or
        exactly (0, 0, 0))."""
        cols = list(columns)
        xyz = np.asarray(self.c3d["data"]["points"], dtype=np.float64)[:3, cols, :]
        xyz = xyz.transpose(2, 1, 0)
        residuals = np.asarray(self.c3d["data"]["meta_points"]["residuals"], dtype=np.float64)
        missing = residuals[0, cols, :].T < 0
        missing |= np.all(xyz == 0.0, axis=2)
        xyz = xyz * scale
        xyz[missing] = np.nan
        return xyz


def open_c3d_points(path: str | Path) -> C3dPoints:
    """Open a C3D with ezc3d after the header checks; InputFileError for a file without
    points or frames, or holding fewer frames than its header says."""
    path = Path(path)
    header = read_c3d_header(path)
    c3d = _open_ezc3d(path)
    params = c3d["parameters"]
    point = params.get("POINT", {})
    shape = np.shape(c3d["data"]["points"])
    _check_points(path, shape, len(_merged(point, "LABELS")), _expected_frames(header, params))
    return C3dPoints(path, header, c3d, point)


def read_c3d(
    path: str | Path, *, subject: str | None = None, duplicates: str = RAISE
) -> MarkerTrajectories:
    """Read the markers of a C3D file into metres; model outputs and unlabelled points dropped.

    subject: keep the markers prefixed `subject:`; None accepts a file with a single subject.
    duplicates: "error" (default) or "first" (keep the first, warn).
    Missing samples (residual < 0, or exactly (0, 0, 0)) become NaN.
    """
    opened = open_c3d_points(path)
    path, params, point = opened.path, opened.c3d["parameters"], opened.point
    raw_labels = opened.labels()
    scale = opened.metres_per_unit()
    units = opened.param("UNITS")
    model_outputs = [x for g in MODEL_OUTPUT_GROUPS for x in _merged(point, g)]
    subjects = params.get("SUBJECTS", {})
    selection = select_markers(
        path,
        raw_labels,
        model_outputs=model_outputs,
        subject=subject,
        file_subjects=[str(s).strip() for s in _param(subjects, "NAMES")],
        duplicates=duplicates,
    )
    positions = opened.points(selection.columns, scale=scale)
    metadata = TrajectoryMetadata(
        subject=selection.subject,
        source_file=str(path),
        original_units=str(units[0]).strip(),
        manufacturer=_manufacturer(params),
        dropped_points=selection.dropped,
        dropped_reasons=selection.dropped_reasons,
        declared_up=_declared_up(opened),
    )
    return MarkerTrajectories(
        labels=selection.labels,
        positions_m=positions,
        rate_hz=opened.rate_hz(),
        first_frame=opened.header.first_frame,
        metadata=metadata,
    )


def _declared_up(opened: C3dPoints) -> str:
    """The up axis POINT:Y_SCREEN declares (markers.lab_frame), "" when none."""
    y_screen = opened.param("Y_SCREEN")
    return declared_up(str(y_screen[0]) if y_screen else "", source=str(opened.path))


def write_c3d(
    markers: MarkerTrajectories, path: str | Path, *, subject_prefix: bool = False
) -> Path:
    """Write `markers` as a C3D in millimetres (float storage), atomically.

    Missing samples are written with residual -1 and coordinates (0, 0, 0); present samples
    with residual 0. Rate and first frame are kept.
    subject_prefix: write labels as `subject:label` (needs metadata.subject).
    """
    import ezc3d

    path = Path(path)
    subject = markers.metadata.subject
    if subject_prefix and not subject:
        raise MarkerError("cannot write a subject prefix: the trajectories have no subject name")
    if not 0 <= markers.first_frame < _SATURATED_FRAME:
        raise MarkerError(f"first frame {markers.first_frame} does not fit a C3D header")
    if markers.n_frames > _SATURATED_FRAME:
        # ezc3d writes the 16-bit frame count saturated and reads back only 65535 frames:
        # refuse rather than lose data silently.
        raise MarkerError(
            f"{path}: {markers.n_frames} frames do not fit a C3D written by ezc3d "
            f"(at most {_SATURATED_FRAME}); write a .trc instead"
        )
    labels = [f"{subject}:{x}" if subject_prefix else x for x in markers.labels]
    c3d = ezc3d.c3d()
    point = c3d["parameters"]["POINT"]
    point["RATE"]["value"] = [markers.rate_hz]
    point["LABELS"]["value"] = labels
    point["UNITS"]["value"] = ["mm"]
    point["DESCRIPTIONS"]["value"] = [""] * len(labels)
    if subject:
        c3d.add_parameter("SUBJECTS", "NAMES", [subject])
        c3d.add_parameter("SUBJECTS", "USES_PREFIXES", int(subject_prefix))
    c3d.add_parameter("MANUFACTURER", "SOFTWARE", ["roofing-pipeline"])
    c3d["data"]["points"], c3d["data"]["meta_points"]["residuals"] = _point_arrays(markers)
    c3d["header"]["points"]["first_frame"] = max(markers.first_frame - 1, 0)
    with atomic_path(path) as tmp:
        # ezc3d appends ".c3d" to any other name (".C3D", ".tmp"), so give it what it wants.
        target = tmp if tmp.name.endswith(".c3d") else tmp.with_name(tmp.name + ".c3d")
        try:
            c3d.write(str(target), first_frame_as_zero=markers.first_frame == 0)
            if target != tmp:
                os.replace(target, tmp)
        finally:
            if target != tmp:
                target.unlink(missing_ok=True)
    return path


def _point_arrays(markers: MarkerTrajectories) -> tuple[np.ndarray, np.ndarray]:
    """ezc3d's (4, points, frames) coordinates in mm and (1, points, frames) residuals."""
    valid = markers.valid.T
    xyz_mm = np.where(valid[..., None], markers.positions_m.transpose(1, 0, 2) * 1000.0, 0.0)
    points = np.ones((4, markers.n_markers, markers.n_frames))
    points[:3] = xyz_mm.transpose(2, 0, 1)
    residuals = np.where(valid, 0.0, -1.0)[None]
    return points, residuals
