"""OpenSim .mot and marker-error .sto text of the IK outputs: headers and rows.

No h5py, Pinocchio or SciPy here: a pool worker formats the rows of the chunks it solved
(pose_maker.ChunkOutputMaker), and `ik` writes them.
"""

from __future__ import annotations

import numpy as np


def mot_header(name: str, n_rows: int, names: tuple[str, ...]) -> str:
    """OpenSim .mot header and column line: angles in degrees, translations in metres."""
    return (
        f"{name}\nversion=1\nnRows={n_rows}\nnColumns={len(names) + 1}\ninDegrees=yes\n\n"
        "Units are S.I. units (second, meters, Newtons, ...)\nAngles are in degrees.\n\n"
        "endheader\n" + "\t".join(("time", *names)) + "\n"
    )


def mot_rows(time_s: np.ndarray, rotational: np.ndarray, coords: np.ndarray) -> np.ndarray:
    """Rows of a .mot file: time, then coordinates with the rotational ones (mask (C,)) in
    degrees and the translational ones in metres."""
    values = coords.copy()
    values[:, rotational] = np.rad2deg(values[:, rotational])
    return np.column_stack([time_s, values])


MARKER_ERROR_COLUMNS = ("time", "total_squared_error", "marker_error_RMS", "marker_error_max")


def marker_errors_header(name: str, n_rows: int) -> str:
    """Header of a marker-error .sto like OpenSim's _ik_marker_errors.sto (metres)."""
    return (
        f"{name}\nversion=1\nnRows={n_rows}\nnColumns=4\ninDegrees=no\n"
        "# RMS over the markers present in each frame; metres\nendheader\n"
        + "\t".join(MARKER_ERROR_COLUMNS)
        + "\n"
    )


def marker_error_rows(time_s: np.ndarray, errors_m: np.ndarray) -> np.ndarray:
    """Per frame: time, total squared error (m^2), RMS and max (m) over present markers."""
    present = np.isfinite(errors_m)
    any_present = present.any(axis=1)
    sq = np.where(present, errors_m, 0.0) ** 2
    total = np.where(any_present, sq.sum(axis=1), np.nan)
    rms = np.sqrt(total / np.maximum(present.sum(axis=1), 1))
    peak = np.where(any_present, np.where(present, errors_m, -1.0).max(axis=1), np.nan)
    return np.column_stack([time_s, total, rms, peak])


def format_lines(rows: np.ndarray) -> np.ndarray:
    """(F,) object array of the tab-separated lines of rows (F, C), 8 significant digits,
    NaN as nan, each ending in a newline."""
    # What np.savetxt(fh, rows, delimiter="\t", fmt="%.8g") writes, formatted in one go
    # rather than row by row (a quarter faster).
    rows = np.asarray(rows, dtype=float)
    lines = np.empty(len(rows), dtype=object)
    if len(rows):
        rows = rows.reshape(len(rows), -1)
        line = "\t".join(["%.8g"] * rows.shape[1]) + "\n"
        lines[:] = ((line * len(rows)) % tuple(rows.ravel().tolist())).splitlines(keepends=True)
    return lines
