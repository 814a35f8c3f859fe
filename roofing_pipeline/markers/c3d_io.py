"""C3D input and output through ezc3d, with the checks ezc3d does not make.

ezc3d reads in a child process within a memory and time bound (c3d_sandbox), after the
parameter section was walked as it walks it (c3d_checks: what would crash it or make it
allocate what the file cannot hold is refused first). ezc3d hangs on a file cut inside its
parameter section and silently returns fewer frames for a file cut inside its data, so the
header is read here first and the frame count checked after. It reads only little-endian
files (big-endian ones are byte-swapped into a copy held in memory), and reads frames with
the parameters' stride even where the header disagrees (the frame layout is then chosen by
the data size, c3d_bytes).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roofing_pipeline.atomic import atomic_path
from roofing_pipeline.errors import InputFileError, MarkerError
from roofing_pipeline.markers.c3d_bytes import (
    BLOCK,
    C3dHeader,
    FrameLayout,
    decode_points,
    fits,
    read_c3d_header,
)
from roofing_pipeline.markers.c3d_open import param_list as _param
from roofing_pipeline.markers.c3d_open import parameter_layout, read_checked
from roofing_pipeline.markers.c3d_sandbox import Ezc3dRead
from roofing_pipeline.markers.lab_frame import declared_up
from roofing_pipeline.markers.labels import MODEL_OUTPUT_GROUPS, RAISE, select_markers
from roofing_pipeline.markers.trajectories import (
    MarkerTrajectories,
    TrajectoryMetadata,
    finite_points,
)
from roofing_pipeline.markers.units import file_metres_per_unit, units_as_read

_BLOCK = BLOCK
_SATURATED_FRAME = 65535  # header frame fields are 16-bit; longer files rely on parameters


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
    """Errors for a file without points or frames, or holding fewer frames than it says.

    More POINT:LABELS than points is valid C3D (the first POINT:USED labels name the points).
    """
    _, n_points, n_frames = shape
    if n_points == 0:
        raise InputFileError(path, "no marker points in the file (POINT:USED is 0)")
    if n_labels < n_points:
        raise InputFileError(path, f"{n_labels} POINT:LABELS for {n_points} points in the data")
    if n_frames == 0:
        raise InputFileError(path, "no frames in the file")
    if expected is not None and n_frames < expected:
        raise InputFileError(
            path, f"truncated C3D: header gives {expected} frames, data holds {n_frames}"
        )


def _point_data(path: Path, header: C3dHeader, read: Ezc3dRead, blob: bytes | None):
    """(points, residuals) as ezc3d arrays: ezc3d's own when the header and parameters agree
    on the frame layout, else decoded with the one layout that fits the data size."""
    params, points, residuals = read.parameters, read.points, read.residuals
    from_header = FrameLayout(header.n_points, header.analog_words)
    from_params = parameter_layout(params)
    if from_header == from_params:
        return points, residuals
    n_frames = _expected_frames(header, params) or np.shape(points)[2]
    word_bytes = 4 if header.scale < 0 else 2
    data_offset = (header.data_start_block - 1) * _BLOCK
    data_bytes = header.size_bytes - data_offset
    fitting = [
        layout
        for layout in (from_header, from_params)
        if fits(layout, data_bytes=data_bytes, n_frames=n_frames, word_bytes=word_bytes)
    ]
    if len(fitting) != 1:
        raise InputFileError(
            path,
            f"header gives {from_header.n_points} points and {from_header.analog_words} "
            f"analog words per frame, parameters {from_params.n_points} and "
            f"{from_params.analog_words} (POINT:USED, ANALOG:USED x rate ratio), and the "
            f"{data_bytes}-byte data fits {'both' if fitting else 'neither'}",
        )
    if blob is None:
        blob = path.read_bytes()
    return decode_points(
        blob,
        endian="<",
        layout=fitting[0],
        data_offset=data_offset,
        n_frames=n_frames,
        scale=header.scale,
    )


@dataclass(frozen=True)
class C3dPoints:
    """A C3D file opened and checked as the marker reader checks it: its header, ezc3d's
    parameters ({group: {name: value}}) and point rate, and the points (the marker reader
    and the Nexus-output reader share it)."""

    path: Path
    header: C3dHeader
    parameters: dict
    frame_rate: float  # the header's point rate (Hz), as ezc3d updates it
    coordinates: np.ndarray  # (4, points, frames) as stored, ezc3d's layout
    residuals: np.ndarray  # (1, points, frames), negative for an invalid sample

    @property
    def point(self) -> dict:
        return self.parameters.get("POINT", {})

    def param(self, name: str) -> list:
        """A POINT parameter's value as a list, [] when absent."""
        return _param(self.point, name)

    def labels(self, name: str = "LABELS") -> list[str]:
        """POINT:LABELS (or another label list, e.g. ANGLES), continuations merged; LABELS
        and DESCRIPTIONS cut to the points in the data (the format allows more entries)."""
        values = _merged(self.point, name)
        if name in ("LABELS", "DESCRIPTIONS"):
            values = values[: np.shape(self.coordinates)[1]]
        return values

    def stored_units(self) -> str:
        """POINT:UNITS as stored, "" when absent or blank."""
        units = self.param("UNITS")
        return str(units[0]).strip() if units else ""

    def metres_per_unit(self, units: str | None = None) -> float:
        """Metres per stored unit, from POINT:UNITS, or `units` (mm, cm, m: --units) for a
        file without them; InputFileError when unknown, missing, or contradicting `units`."""
        missing = (
            "POINT:UNITS missing: cannot tell millimetres from metres (give --units mm, cm or m)"
        )
        return file_metres_per_unit(
            self.path, self.stored_units(), units, field="POINT:UNITS", missing=missing
        )

    def rate_hz(self) -> float:
        """POINT:RATE, else the header's rate (Hz); InputFileError when not positive."""
        rate = self.param("RATE")
        value = float(rate[0]) if rate else self.frame_rate
        if not (np.isfinite(value) and value > 0):
            where = "POINT:RATE" if rate else "the header's frame rate"
            raise InputFileError(self.path, f"{where} is {value:g} Hz: the frames have no clock")
        return value

    def points(self, columns, *, scale: float = 1.0) -> np.ndarray:
        """(frames, len(columns), 3) times `scale`, NaN where missing (residual < 0, not
        finite, or exactly (0, 0, 0))."""
        cols = list(columns)
        xyz = np.asarray(self.coordinates, dtype=np.float64)[:3, cols, :]
        xyz = xyz.transpose(2, 1, 0)
        residuals = np.asarray(self.residuals, dtype=np.float64)
        missing = residuals[0, cols, :].T < 0
        missing |= np.all(xyz == 0.0, axis=2)
        missing |= ~finite_points(xyz)
        xyz = xyz * scale
        xyz[missing] = np.nan
        return xyz


def open_c3d_points(path: str | Path) -> C3dPoints:
    """Open a C3D with ezc3d after the header and parameter checks, in a bounded child
    process; InputFileError for a file without points or frames, or holding fewer frames
    than its header says."""
    path = Path(path)
    header = read_c3d_header(path)
    read, blob = read_checked(path, header)
    params = read.parameters
    coordinates, residuals = _point_data(path, header, read, blob)
    shape = np.shape(coordinates)
    labels = _merged(params.get("POINT", {}), "LABELS")
    _check_points(path, shape, len(labels), _expected_frames(header, params))
    return C3dPoints(path, header, params, read.frame_rate, coordinates, residuals)


def read_c3d(
    path: str | Path,
    *,
    subject: str | None = None,
    duplicates: str = RAISE,
    units: str | None = None,
) -> MarkerTrajectories:
    """Read the markers of a C3D file into metres; model outputs and unlabelled points dropped.

    subject: keep the markers prefixed `subject:`; None accepts a file with a single subject.
    duplicates: "error" (default) or "first" (keep the first, warn).
    units: the length unit of a file without POINT:UNITS ("mm", "cm", "m"); a file whose
        POINT:UNITS says otherwise is refused.
    Missing samples (residual < 0, not finite, or exactly (0, 0, 0)) become NaN.
    """
    opened = open_c3d_points(path)
    path, params, point = opened.path, opened.parameters, opened.point
    raw_labels = opened.labels()
    scale = opened.metres_per_unit(units)
    rate = opened.rate_hz()
    model_outputs = [x for g in MODEL_OUTPUT_GROUPS for x in _merged(point, g)]
    output_groups = [
        g for g in MODEL_OUTPUT_GROUPS if any(str(x).strip() for x in _merged(point, g))
    ]
    subjects = params.get("SUBJECTS", {})
    selection = select_markers(
        path,
        raw_labels,
        model_outputs=model_outputs,
        subject=subject,
        file_subjects=[str(s).strip() for s in _param(subjects, "NAMES")],
        duplicates=duplicates,
        descriptions=opened.labels("DESCRIPTIONS"),
        output_groups=output_groups,
    )
    positions = opened.points(selection.columns, scale=scale)
    metadata = TrajectoryMetadata(
        subject=selection.subject,
        source_file=str(path),
        original_units=units_as_read(opened.stored_units(), units),
        manufacturer=_manufacturer(params),
        dropped_points=selection.dropped,
        dropped_reasons=selection.dropped_reasons,
        declared_up=_declared_up(opened),
    )
    # Its first frame at 0 s whatever POINT first_frame says, as OpenSim 4.6 reads a C3D
    # (C3DFileAdapter: marker_times[f] = 0 + f * time_step, "TODO: 0 should be start_time").
    return MarkerTrajectories(
        labels=selection.labels,
        positions_m=positions,
        rate_hz=rate,
        first_frame=opened.header.first_frame,
        metadata=metadata,
        start_time_s=0.0,
    )


def _declared_up(opened: C3dPoints) -> str:
    """The up axis POINT:Y_SCREEN declares (markers.lab_frame), "" when none."""
    y_screen = opened.param("Y_SCREEN")
    return declared_up(str(y_screen[0]) if y_screen else "", source=str(opened.path))


def write_c3d(
    markers: MarkerTrajectories,
    path: str | Path,
    *,
    subject_prefix: bool = False,
    parameters: Mapping[str, Mapping[str, float]] | None = None,
) -> Path:
    """Write `markers` as a C3D in millimetres (float storage), atomically.

    Missing samples are written with residual -1 and coordinates (0, 0, 0); present samples
    with residual 0. Rate and first frame are kept; a start time other than 0 cannot be (a C3D
    reads back from 0 s, here and in OpenSim), which warns.
    subject_prefix: write labels as `subject:label` (needs metadata.subject).
    parameters: more numeric parameters, {group: {name: value}} (Nexus writes a subject's
        measurements as PROCESSING:Bodymass, kg, and PROCESSING:Height, mm).
    """
    import ezc3d

    path = Path(path)
    if markers.start_time_s != 0.0:
        warnings.warn(
            f"{path}: a C3D keeps no start time (its first frame reads as 0 s); the trial's "
            f"clock started at {markers.start_time_s:g} s (write a .trc to keep it)",
            stacklevel=3,
        )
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
    for group, values in (parameters or {}).items():
        for name, value in values.items():
            c3d.add_parameter(group, name, [float(value)])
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
