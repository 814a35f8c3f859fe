"""A C3D file to what ezc3d reads of it: the raw checks first, the byte order, the bounded
read, and the lenient read's check against the bytes (c3d_checks, c3d_sandbox)."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from roofing_pipeline.errors import InputFileError
from roofing_pipeline.markers.c3d_bytes import (
    BLOCK,
    INTEL,
    C3dHeader,
    FrameLayout,
    decode_points,
    swap_byte_order,
)
from roofing_pipeline.markers.c3d_checks import char_values, check_for_ezc3d, walk_parameters
from roofing_pipeline.markers.c3d_sandbox import Ezc3dRead, read_limits, run_ezc3d


def head_bytes(path: Path, header: C3dHeader) -> bytes:
    """The header and parameter section (up to the data) of a checked C3D file."""
    try:
        with path.open("rb") as f:
            first = f.read(BLOCK)
            f.seek(0)
            size = max((first[0] - 1 + 256) * BLOCK, (header.data_start_block - 1) * BLOCK)
            return f.read(size)
    except OSError as exc:
        raise InputFileError(path, f"cannot read: {exc.strerror or exc}") from exc


def read_checked(path: Path, header: C3dHeader) -> tuple[Ezc3dRead, bytes | None]:
    """ezc3d's reading (bounded, c3d_sandbox) and the little-endian bytes it read when they
    are in memory: a big-endian file is byte-swapped first (ezc3d reads Intel/DEC only)."""
    blob = path.read_bytes() if header.endian == ">" else head_bytes(path, header)
    section = walk_parameters(blob, header, path=path)
    check_for_ezc3d(section, blob, header, path=path)
    limits = read_limits(header.size_bytes)
    if header.endian == ">":
        try:
            blob = swap_byte_order(blob, source_endian=">", processor=INTEL)
        except (struct.error, ValueError, IndexError) as exc:
            raise InputFileError(path, f"corrupt big-endian (MIPS) C3D: {exc}") from exc
        read = run_ezc3d(path, data=blob, lenient=section.slack, limits=limits)
    else:
        read = run_ezc3d(path, lenient=section.slack, limits=limits)
        blob = None
    if section.slack:
        # ezc3d's lenient mode follows the offsets; what it read is checked against the bytes.
        blob = blob if blob is not None else path.read_bytes()
        _check_lenient_read(path, header, section, read, blob)
    return read, blob


def _check_lenient_read(path, header, section, read: Ezc3dRead, blob: bytes) -> None:
    """InputFileError unless ezc3d's lenient reading has the labels and (Intel-order data,
    frames laid out as the header says) the points of the raw bytes."""
    point = read.parameters.get("POINT", {})
    record = section.find("POINT", "LABELS")
    if record is not None:
        raw = char_values(blob, record)[: len(param_list(point, "LABELS"))]
        if [str(x).strip() for x in param_list(point, "LABELS")] != raw:
            raise InputFileError(path, "read leniently, its POINT:LABELS disagree with its bytes")
    layout = FrameLayout(header.n_points, header.analog_words)
    if blob[(blob[0] - 1) * BLOCK + 3] != INTEL or layout != parameter_layout(read.parameters):
        return  # DEC floats, or points decoded from the bytes anyway (_point_data)
    n_frames = np.shape(read.points)[2]
    xyz, residuals = decode_points(blob, endian="<", layout=layout, n_frames=n_frames,
                                   data_offset=(header.data_start_block - 1) * BLOCK,
                                   scale=header.scale)  # fmt: skip
    mine, theirs = xyz[:3], np.asarray(read.points, dtype=float)[:3]
    both = (residuals >= 0) & np.isfinite(theirs).all(axis=0)
    if not np.allclose(mine[:, both[0]], theirs[:, both[0]], rtol=1e-7, atol=1e-6):
        raise InputFileError(path, "read leniently, its points disagree with its bytes")


def param_list(group: dict, name: str) -> list:
    """A parameter's value as a list, [] when absent."""
    if name not in group:
        return []
    value = group[name]
    return list(np.ravel(value)) if isinstance(value, np.ndarray) else list(value)


def parameter_layout(params) -> FrameLayout:
    point, analog = params.get("POINT", {}), params.get("ANALOG", {})
    used = param_list(point, "USED")
    channels = param_list(analog, "USED")
    point_rate, analog_rate = param_list(point, "RATE"), param_list(analog, "RATE")
    per_frame = 1
    if point_rate and analog_rate and float(point_rate[0]) > 0:
        per_frame = round(float(analog_rate[0]) / float(point_rate[0]))
    n_channels = int(channels[0]) if channels else 0
    return FrameLayout(int(used[0]) if used else 0, n_channels * per_frame)
