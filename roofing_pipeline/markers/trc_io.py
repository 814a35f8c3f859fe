"""TRC (OpenSim marker file) input and output.

Layout (tab-separated):
    PathFileType  4  (X/Y/Z)  name.trc
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame  ...
    <values of the keys above>
    Frame#  Time  LASI  <tab> <tab>  RASI ...
    <tab> <tab>  X1  Y1  Z1  X2  Y2  Z2 ...
    <blank line>
    1  0  x  y  z ... <tab>        (missing samples as empty fields, a tab at the end)

The Time column is the trial's clock (OpenSim's tools take their frames' times from it): its
times are kept (sample_times_s), the first as the record's start_time_s.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roofing_pipeline.atomic import write_text
from roofing_pipeline.errors import InputFileError, MarkerError
from roofing_pipeline.markers.labels import RAISE, select_markers
from roofing_pipeline.markers.trajectories import (
    MarkerTrajectories,
    TrajectoryMetadata,
    finite_points,
)
from roofing_pipeline.markers.units import file_metres_per_unit, units_as_read

_HEADER_KEYS = (
    "DataRate",
    "CameraRate",
    "NumFrames",
    "NumMarkers",
    "Units",
    "OrigDataRate",
    "OrigDataStartFrame",
    "OrigNumFrames",
)
# Decimals written per unit: both give 1e-9 m resolution.
_DECIMALS = {"mm": 6, "m": 9}
# How far (in sample periods) a Time value may stray from first + k / DataRate: times printed
# to the millisecond (OpenSim's example files: 0.017 for 1/60 s) are off by up to 0.03 periods
# at 60 Hz, 0.25 at 500 Hz; a dropped row or a wrong DataRate is a period or more.
_TIME_SLACK_PERIODS = 0.25


def _fields(line: str) -> list[str]:
    return [f.strip() for f in line.rstrip("\r\n").split("\t")]


def _read_lines(path: Path) -> list[str]:
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputFileError(path, "not a TRC file (not UTF-8 text)") from None
    except OSError as exc:
        raise InputFileError(path, f"cannot read: {exc.strerror or exc}") from exc
    if not text:
        raise InputFileError(path, "empty file (0 bytes)")
    lines = text.splitlines()
    if not lines[0].startswith("PathFileType"):
        raise InputFileError(path, "not a TRC file (first line is not PathFileType)")
    if len(lines) < 5:
        raise InputFileError(path, f"truncated TRC: {len(lines)} lines, the header needs 5")
    return lines


def _header(path: Path, lines: list[str]) -> dict[str, str]:
    keys, values = _fields(lines[1]), _fields(lines[2])
    header = {k: v for k, v in zip(keys, values, strict=False) if k}
    if not header.get("DataRate"):
        raise InputFileError(path, "TRC header has no DataRate value (line 2-3)")
    return header


def _scale(path: Path, stored: str, units: str | None) -> float:
    """Metres per unit: the header's Units, else `units` (--units); InputFileError when
    neither says or they disagree."""
    missing = "TRC header has no Units value (line 2-3; give --units)"
    return file_metres_per_unit(path, stored, units, field="TRC Units", missing=missing)


def _labels(path: Path, lines: list[str]) -> list[str]:
    names = _fields(lines[3])
    if [n.lower() for n in names[:2]] != ["frame#", "time"]:
        raise InputFileError(path, "TRC line 4 must start with Frame# and Time")
    labels = [n for n in names[2:] if n]
    coords = [c for c in _fields(lines[4])[2:] if c]
    expected = [f"{axis}{i}" for i in range(1, len(labels) + 1) for axis in "XYZ"]
    if [c.upper() for c in coords] != expected:
        raise InputFileError(
            path,
            f"TRC line 5 has {len(coords)} coordinate columns for {len(labels)} markers "
            f"(expected {len(expected)}: X1 Y1 Z1 ... Z{len(labels)})",
        )
    return labels


def _number(path: Path, text: str, line_no: int) -> float:
    if not text:
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise InputFileError(path, f"line {line_no}: {text!r} is not a number") from None


@dataclass(frozen=True)
class _Table:
    """The data rows: values (rows, 2 + 3 * markers), NaN for empty fields; `written`
    (rows, 3 * markers) False where a coordinate field is empty; the file line of each row;
    the first Frame# (1 when none)."""

    values: np.ndarray
    written: np.ndarray
    line_numbers: np.ndarray
    first_frame: int


def _data(path: Path, lines: list[str], n_markers: int) -> _Table:
    """The data rows of a TRC (InputFileError naming the line of a malformed one)."""
    width = 2 + 3 * n_markers
    # Filled row by row: a list of Python floats would cost ~4x the array on long trials.
    table = np.empty((len(lines) - 5, width))
    line_numbers = np.empty(len(lines) - 5, dtype=np.int64)
    empty_fields: dict[int, np.ndarray] = {}  # rows with empty fields: which
    n_rows = 0
    for line_no, line in enumerate(lines[5:], start=6):
        if not line.strip():
            continue
        fields = line.rstrip("\r\n").split("\t")
        if len(fields) < width or any(f.strip() for f in fields[width:]):
            raise InputFileError(
                path,
                f"line {line_no} has {len(fields)} fields, expected {width} (Frame#, Time, "
                f"X Y Z of {n_markers} markers)",
            )
        try:  # NumPy parses a full row at C speed (surrounding blanks allowed, as float's)
            table[n_rows] = fields[:width]
        except ValueError:  # empty fields (missing samples), or a bad value to name
            table[n_rows] = [_number(path, f.strip(), line_no) for f in fields[:width]]
            empty_fields[n_rows] = np.array([not f.strip() for f in fields[2:width]])
        line_numbers[n_rows] = line_no
        n_rows += 1
    if not n_rows:
        raise InputFileError(path, "TRC has no data rows")
    table, line_numbers = table[:n_rows], line_numbers[:n_rows]
    _check_frames_increase(path, table[:, 0], line_numbers)
    written = np.ones((n_rows, width - 2), dtype=bool)
    for row, empty in empty_fields.items():
        written[row] = ~empty
    first = table[0, 0]
    return _Table(table, written, line_numbers, int(first) if np.isfinite(first) else 1)


def _non_finite(path: Path, table: _Table, labels, columns) -> int:
    """Samples of the kept markers written as numbers that are not finite (nan, inf, or out
    of range such as 1e400): read as missing, counted, and warned about once."""
    coords = table.values[:, 2:]
    bad = (table.written & ~np.isfinite(coords)).reshape(len(coords), -1, 3).any(axis=2)
    bad = bad[:, list(columns)]
    if not bad.any():
        return 0
    row, col = (int(i[0]) for i in np.nonzero(bad))
    warnings.warn(
        f"{path}: {int(bad.sum())} samples hold numbers that are not finite (nan, inf or out "
        f"of range, e.g. 1e400), the first on line {table.line_numbers[row]} "
        f"({labels[columns[col]]}): read as missing",
        stacklevel=3,
    )
    return int(bad.sum())


def _check_frames_increase(path: Path, frames: np.ndarray, line_numbers: np.ndarray) -> None:
    """InputFileError at the first Frame# not above the one before (a repeated or
    reordered frame would be read as an extra sample a period later)."""
    numbered = np.flatnonzero(np.isfinite(frames))
    steps = np.diff(frames[numbered])
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        before, row = numbered[bad[0]], numbered[bad[0] + 1]
        what = "repeats" if frames[row] == frames[before] else "goes back from"
        raise InputFileError(
            path,
            f"line {line_numbers[row]}: Frame# {frames[row]:g} {what} frame "
            f"{frames[before]:g} of line {line_numbers[before]}; frames must increase",
        )


def _check_counts(path: Path, header: dict[str, str], n_rows: int, n_markers: int) -> None:
    """Warn when the header counts disagree with the file; the rows and labels are trusted."""
    for key, actual, what in (
        ("NumFrames", n_rows, "data rows"),
        ("NumMarkers", n_markers, "markers"),
    ):
        stated = header.get(key, "")
        if stated and stated != str(actual):
            warnings.warn(
                f"{path}: TRC header says {key} {stated} but the file has {actual} {what}; "
                f"using the {what}",
                stacklevel=3,
            )


def read_trc(
    path: str | Path,
    *,
    subject: str | None = None,
    duplicates: str = RAISE,
    units: str | None = None,
) -> MarkerTrajectories:
    """Read an OpenSim TRC file into metres; empty fields and exact (0, 0, 0) are missing,
    and so are numbers that are not finite (counted: metadata.non_finite_samples, a warning).

    subject: keep the markers prefixed `subject:`; None accepts a file with a single subject.
    duplicates: "error" (default) or "first" (keep the first, warn).
    units: the length unit of a file whose Units field is empty; one that says otherwise
        is refused.
    """
    path = Path(path)
    lines = _read_lines(path)
    header = _header(path, lines)
    raw_labels = _labels(path, lines)
    if not raw_labels:
        raise InputFileError(path, "no marker columns in the TRC file")
    scale = _scale(path, header.get("Units", ""), units)
    rate = _number(path, header["DataRate"], 3)
    if not (rate > 0 and math.isfinite(rate)):
        raise InputFileError(path, f"TRC DataRate must be positive, got {header['DataRate']}")
    data = _data(path, lines, len(raw_labels))
    table, first_frame = data.values, data.first_frame
    _check_counts(path, header, len(table), len(raw_labels))
    start_time, sample_times = _times(path, table[:, 1], rate)
    selection = select_markers(path, raw_labels, subject=subject, duplicates=duplicates)
    non_finite = _non_finite(path, data, raw_labels, selection.columns)
    xyz = table[:, 2:].reshape(len(table), len(raw_labels), 3)[:, list(selection.columns)]
    xyz = xyz * scale
    xyz[np.all(xyz == 0.0, axis=2)] = np.nan
    xyz[~finite_points(xyz)] = np.nan
    metadata = TrajectoryMetadata(
        subject=selection.subject,
        source_file=str(path),
        original_units=units_as_read(header.get("Units", ""), units),
        dropped_points=selection.dropped,
        dropped_reasons=selection.dropped_reasons,
        non_finite_samples=non_finite,
    )
    return MarkerTrajectories(
        labels=selection.labels,
        positions_m=xyz,
        rate_hz=rate,
        first_frame=first_frame,
        metadata=metadata,
        start_time_s=start_time,
        sample_times_s=sample_times,
    )


def _times(path: Path, times: np.ndarray, rate: float) -> tuple[float, np.ndarray | None]:
    """(start time (s), the sample times to keep or None) of a TRC's Time column. The times
    are the column's own, as OpenSim's tools take them (a column printed to the millisecond,
    as Gait2354's, keeps its 0.417 s); a column that strays from start + k / rate by more than
    a quarter period, or has rows without a time, warns once and gives start + k / rate."""
    rows = np.flatnonzero(np.isfinite(times))
    if not len(rows):
        warnings.warn(f"{path}: the TRC Time column is empty; times taken from 0 s", stacklevel=3)
        return 0.0, None
    start = float(times[rows[0]] - rows[0] / rate)
    off = np.abs(times[rows] - (start + rows / rate)) * rate
    worst = int(np.argmax(off))
    if off[worst] > _TIME_SLACK_PERIODS or len(rows) < len(times):
        row = int(rows[worst])
        warnings.warn(
            f"{path}: the TRC Time column does not step by 1/DataRate ({rate:g} Hz): row "
            f"{row + 1} is at {times[row]:g} s, not {start + row / rate:g} s"
            + (f", {len(times) - len(rows)} rows have no time" if len(rows) < len(times) else "")
            + f"; times taken as {start:g} s + k / {rate:g} Hz",
            stacklevel=3,
        )
        return start, None
    return float(times[0]), times.copy()


def _format_rows(markers: MarkerTrajectories, units: str) -> list[str]:
    scale = 1000.0 if units == "mm" else 1.0
    fmt = f"{{:.{_DECIMALS[units]}f}}"
    values = markers.positions_m.reshape(markers.n_frames, -1) * scale
    time_s = markers.time_s
    rows = []
    for i, row in enumerate(values):
        cells = ["" if math.isnan(v) else fmt.format(v) for v in row]
        time = f"{time_s[i]:.10g}"
        # The trailing tab keeps a missing last marker's empty fields for OpenSim, whose
        # tokenizer drops only an empty field at the very end of the line.
        rows.append("\t".join([str(markers.first_frame + i), time, *cells]) + "\t")
    return rows


def write_trc(
    markers: MarkerTrajectories,
    path: str | Path,
    *,
    units: str = "mm",
    subject_prefix: bool = False,
) -> Path:
    """Write `markers` as an OpenSim TRC file, atomically.

    units: "mm" (6 decimals) or "m" (9 decimals); missing samples are empty fields.
    subject_prefix: write labels as `subject:label` (needs metadata.subject).
    """
    path = Path(path)
    if units not in _DECIMALS:
        raise MarkerError(f"TRC units must be one of {', '.join(_DECIMALS)}, got {units!r}")
    subject = markers.metadata.subject
    if subject_prefix and not subject:
        raise MarkerError("cannot write a subject prefix: the trajectories have no subject name")
    labels = [f"{subject}:{x}" if subject_prefix else x for x in markers.labels]
    rate = f"{markers.rate_hz:.10g}"
    n, m = markers.n_frames, markers.n_markers
    values = (rate, rate, n, m, units, rate, markers.first_frame, n)
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "\t".join(_HEADER_KEYS),
        "\t".join(str(v) for v in values),
        "Frame#\tTime\t" + "\t".join(f"{x}\t\t" for x in labels),
        "\t\t" + "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, m + 1)),
        "",
        *_format_rows(markers, units),
    ]
    write_text(path, "\n".join(lines) + "\n")
    return path
