"""Read and write marker files, choosing the format from the file suffix (.c3d, .trc)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from roofing_pipeline.errors import InputFileError, MarkerError
from roofing_pipeline.markers.c3d_io import read_c3d, write_c3d
from roofing_pipeline.markers.lab_frame import resolve_lab_up, to_file, to_lab
from roofing_pipeline.markers.labels import RAISE
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.markers.trc_io import read_trc, write_trc

MARKER_SUFFIXES = (".c3d", ".trc")


def read_markers(
    path: str | Path,
    *,
    subject: str | None = None,
    duplicates: str = RAISE,
    lab_up: str | None = None,
    units: str | None = None,
) -> MarkerTrajectories:
    """Read a C3D or TRC file into a MarkerTrajectories record in metres, in the lab frame
    (Z up; a Y-up file is rotated, see markers.lab_frame).

    subject: keep the markers prefixed `subject:`; None accepts a file with a single subject.
    duplicates: "error" (default) raises on a repeated label; "first" keeps the first and warns.
    lab_up: the file's up axis, "Z" or "Y"; None takes the file's declaration, else Z
        (`scale` and `ik` then check it against the markers: markers.up_axis).
    units: the length unit ("mm", "cm", "m") of a file that does not say (a C3D without
        POINT:UNITS); a file that says otherwise is refused.
    A file without a single present sample is refused, as one without markers is.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if not path.is_file():
        raise InputFileError(path, "no such file" if not path.exists() else "not a file")
    if suffix == ".c3d":
        markers = read_c3d(path, subject=subject, duplicates=duplicates, units=units)
    elif suffix == ".trc":
        markers = read_trc(path, subject=subject, duplicates=duplicates, units=units)
    else:
        raise InputFileError(path, f"unknown marker file type {suffix!r} (expected .c3d or .trc)")
    if not markers.valid.any():
        raise InputFileError(
            path, "no marker data (invalid, NaN or (0, 0, 0) samples only): every marker is "
            "missing in every frame"
        )  # fmt: skip
    up, source = resolve_lab_up(lab_up, markers.metadata.declared_up, source=str(path))
    metadata = dataclasses.replace(markers.metadata, lab_up=up, lab_up_source=source)
    return markers.replace(positions_m=to_lab(markers.positions_m, up), metadata=metadata)


def in_file_axes(markers: MarkerTrajectories) -> MarkerTrajectories:
    """Lab-frame trajectories turned back into the axes of the file they were read from
    (metadata.lab_up), to write a file that reads like its source."""
    up = markers.metadata.lab_up
    return markers.replace(positions_m=to_file(markers.positions_m, up))


def check_output_suffix(path: str | Path) -> Path:
    """The path if its suffix is a marker format we write; MarkerError otherwise."""
    path = Path(path)
    if path.suffix.lower() not in MARKER_SUFFIXES:
        raise MarkerError(f"{path}: output must end in .c3d or .trc, got {path.suffix!r}")
    return path


def write_markers(
    markers: MarkerTrajectories,
    path: str | Path,
    *,
    trc_units: str = "mm",
    subject_prefix: bool = False,
) -> Path:
    """Write a C3D (mm) or TRC file chosen by suffix, atomically; returns the path.

    trc_units: "mm" or "m" for TRC output (C3D is always written in mm).
    subject_prefix: write labels as `subject:label`.
    """
    path = check_output_suffix(path)
    if path.suffix.lower() == ".c3d":
        return write_c3d(markers, path, subject_prefix=subject_prefix)
    return write_trc(markers, path, units=trc_units, subject_prefix=subject_prefix)
