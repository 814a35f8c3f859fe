"""What would make ezc3d crash, run away or refuse a sound file, checked on the raw bytes first.

ezc3d (1.7) follows the parameter records as the C3D user guide chains them (each record's
16-bit offset, read unsigned, points to the next) and trusts every count it meets: a record
whose dimensions claim 255^4 values makes it read and store billions of values (12.6 GB of
memory on a 400 kB file), a description length of 128 or more asks for 4 GB, a character
parameter without dimensions, a negative dimension count or an analog channel without
ANALOG:SCALE or ANALOG:OFFSET values makes it read out of bounds (signal 11). Here the chain
is walked as ezc3d walks it, within the parameter section, and each of those is refused in
one line before ezc3d opens the file. The cost is bounded by the section (at most 255 blocks).

A record followed by unused bytes before the next one ("slack", as some SGI-era writers
leave) is sound, but strict ezc3d refuses it ("The format is not standard"): such a section
is read with ezc3d's ignoreBadFormatting, which follows the offsets (c3d_io checks the
points it reads against the raw bytes).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roofing_pipeline.errors import InputFileError
from roofing_pipeline.markers.c3d_bytes import (
    BLOCK,
    WORD_BYTES,
    C3dHeader,
    ParameterRecord,
    parameter_values,
)

# A frame of more values than the data section holds is garbage; one of more than this many
# values (ezc3d stores each as an object of ~50 bytes) would cost memory the file does not
# justify, whatever the data section's size.
_MAX_FRAME_VALUES = 1 << 20
# Parameters ezc3d reads as [0] whenever present (an empty one is read out of bounds).
_SCALARS = (("POINT", "USED"), ("POINT", "RATE"), ("POINT", "SCALE"), ("POINT", "FRAMES"),
            ("ANALOG", "USED"), ("ANALOG", "RATE"), ("ANALOG", "GEN_SCALE"))  # fmt: skip


@dataclass(frozen=True)
class ParameterSection:
    """The parameter records as ezc3d reads them, and whether any leaves slack after it.

    records: every parameter (group records resolved to their names); slack: some record's
    offset points past its end (strict ezc3d refuses such a file; its lenient mode reads it).
    """

    records: tuple[ParameterRecord, ...]
    slack: bool

    def find(self, group: str, name: str) -> ParameterRecord | None:
        for record in self.records:
            if (record.group, record.name) == (group, name):
                return record
        return None


def _byte(blob: bytes, pos: int, *, signed: bool) -> int:
    return struct.unpack("b" if signed else "B", blob[pos : pos + 1])[0]


def section_extent(header: C3dHeader, blob: bytes) -> tuple[int, int]:
    """[start, end) of the parameter section: its declared blocks, or up to the data when
    the header puts the data further (bytes of the file)."""
    start = (blob[0] - 1) * BLOCK
    declared = start + blob[start + 2] * BLOCK
    end = max(declared, (header.data_start_block - 1) * BLOCK)
    return start, min(end, header.size_bytes, len(blob))


def walk_parameters(blob: bytes, header: C3dHeader, *, path: Path) -> ParameterSection:
    """The records of the parameter section in the order ezc3d reads them; InputFileError
    naming the record (its byte offset and name) that would make ezc3d read past
    the section, allocate what the file cannot hold, or read out of bounds.

    blob: the file's bytes, at least the header and the parameter section.
    """
    start, end = section_extent(header, blob)
    first_byte, checksum = blob[start], blob[start + 1]
    if (first_byte, checksum) == (0, 0):
        first_byte = 1  # Qualisys leaves both 0: ezc3d reads on from byte 4, as here
    pos = start + 3 + first_byte
    raw: list[tuple[int, str, int, int, int, tuple[int, ...]]] = []
    groups: dict[int, str] = {}
    slack = first_byte != 1
    while True:
        if pos >= end:
            if pos < len(blob) and blob[pos] != 0:
                _corrupt(path, pos, f"the record chain runs past the section's end (byte {end})")
            break
        n_chars = _byte(blob, pos, signed=True)
        if n_chars == 0:
            break
        record = _record(blob, pos, abs(n_chars), end, path)
        group_id, name, after, type_code, dims, record_end = record
        (offset,) = struct.unpack(header.endian + "H", blob[after : after + 2])
        following = after + offset if offset else None
        if following is not None and following < record_end:
            _corrupt(path, pos, f"{name!r} overlaps the next record (offset {offset})")
        slack |= following is not None and following > record_end
        if group_id < 0:
            groups[-group_id] = name.upper()
        else:
            raw.append((group_id, name.upper(), pos + 2, after, type_code, dims))
        if following is None:
            break
        pos = following
    records = tuple(
        ParameterRecord(groups.get(g, f"group {g}"), name, t, dims, name_at, after + 4 + len(dims))
        for g, name, name_at, after, t, dims in raw
    )
    return ParameterSection(records, slack)


def _corrupt(path: Path, pos: int, problem: str):
    raise InputFileError(path, f"corrupt C3D parameter section: record at byte {pos}: {problem}")


def _record(blob: bytes, pos: int, n_chars: int, end: int, path: Path):
    """(group id, name, offset position, type or 0, dims, end) of the record at pos."""
    after = pos + 2 + n_chars
    if after + 3 > end:
        _corrupt(path, pos, f"a record of a {n_chars}-character name runs past the section")
    group_id = _byte(blob, pos + 1, signed=True)
    name = blob[pos + 2 : pos + 2 + n_chars].decode("latin-1")
    if after + (3 if group_id < 0 else 4) > end:
        _corrupt(path, pos, f"{name!r} runs past the section's end (byte {end})")
    if group_id < 0:
        return group_id, name, after, 0, (), _description_end(blob, after + 2, end, pos, path)
    type_code = _byte(blob, after + 2, signed=True)
    if type_code not in WORD_BYTES:
        _corrupt(path, pos, f"{name!r} has type {type_code} (expected -1, 1, 2 or 4)")
    n_dims = _byte(blob, after + 3, signed=True)
    if n_dims < 0 or (n_dims == 0 and type_code == -1):
        what = "a negative dimension count" if n_dims < 0 else "no dimensions (a character)"
        _corrupt(path, pos, f"{name!r} has {what}, which ezc3d reads out of bounds")
    dims = tuple(blob[after + 4 : after + 4 + n_dims])
    values = int(np.prod(dims, dtype=np.int64)) if dims else 1
    data_end = after + 4 + n_dims + values * WORD_BYTES[type_code]
    if data_end + 1 > end:
        _corrupt(
            path,
            pos,
            f"{name!r} claims {values} values of dimensions {dims}, past the section's "
            f"end (byte {end})",
        )
    return group_id, name, after, type_code, dims, _description_end(blob, data_end, end, pos, path)


def _description_end(blob: bytes, at: int, end: int, pos: int, path: Path) -> int:
    """End of the description whose length byte is at `at` (ezc3d reads it signed)."""
    length = _byte(blob, at, signed=True)
    if length < 0:
        _corrupt(path, pos, f"its description length byte {blob[at]} reads as {length} "
                            "(ezc3d would ask for 4 GB)")  # fmt: skip
    if at + 1 + length > end:
        _corrupt(path, pos, f"its {length}-character description runs past the section")
    return at + 1 + length


def check_for_ezc3d(section: ParameterSection, blob: bytes, header: C3dHeader, *, path: Path):
    """InputFileError for parameters that crash ezc3d or make it allocate more than the data
    section holds: an empty scalar it reads as [0], analog channels without any ANALOG:SCALE
    or ANALOG:OFFSET value, no points (in the header and POINT:USED), or a frame of more
    values than the data holds."""

    def values(group: str, name: str) -> np.ndarray | None:
        record = section.find(group, name)
        return None if record is None else parameter_values(blob, record, endian=header.endian)

    for group, name in _SCALARS:
        found = values(group, name)
        if found is not None and found.size == 0:
            raise InputFileError(path, f"{group}:{name} holds no value (ezc3d reads its first)")
    points = _count(values("POINT", "USED"), "POINT:USED", path)
    channels = _count(values("ANALOG", "USED"), "ANALOG:USED", path)
    if points < 0 or channels < 0:
        raise InputFileError(path, f"negative POINT:USED {points} or ANALOG:USED {channels}")
    if points == 0 and header.n_points == 0:
        raise InputFileError(path, "no marker points in the file (POINT:USED is 0)")
    subframes = _subframes(header, values, channels)
    if channels and subframes:
        for name in ("SCALE", "OFFSET"):
            found = values("ANALOG", name)
            if found is None or found.size == 0:
                raise InputFileError(
                    path, f"ANALOG:USED is {channels} but ANALOG:{name} holds no value"
                )
    per_frame = 4 * points + channels * subframes
    data_words = (header.size_bytes - (header.data_start_block - 1) * BLOCK) // 2
    if per_frame > max(data_words, _MAX_FRAME_VALUES):
        raise InputFileError(
            path,
            f"a frame of {points} points and {channels} analog channels x {subframes} "
            f"samples ({per_frame} values) is more than the file's data holds",
        )


def _count(found: np.ndarray | None, what: str, path: Path) -> int:
    value = _first(found, 0)
    if not np.isfinite(value):
        raise InputFileError(path, f"{what} is {value} (a count)")
    return int(value)


def _first(found: np.ndarray | None, default: float) -> float:
    return default if found is None or not found.size else found.ravel()[0].item()


def _subframes(header: C3dHeader, values, channels: int) -> int:
    """Analog samples per channel and frame, as ezc3d derives them (ANALOG:RATE / POINT:RATE
    when the point rate is at least 1 Hz, else the header's analog words per channel)."""
    point_rate = _first(values("POINT", "RATE"), 0.0)
    analog_rate = _first(values("ANALOG", "RATE"), 0.0)
    if point_rate >= 1 and np.isfinite(analog_rate):
        return int(max(analog_rate, 0.0) // point_rate)
    return header.analog_words // channels if channels else 0


def char_values(blob: bytes, record: ParameterRecord) -> list[str]:
    """A character parameter's strings (the first dimension is the length), trailing blanks
    stripped as ezc3d strips them."""
    if not record.dims:
        return []
    length, count = record.dims[0], int(np.prod(record.dims[1:], dtype=np.int64))
    raw = blob[record.data_offset : record.data_offset + length * count].decode("latin-1")
    return [raw[k * length : (k + 1) * length].rstrip(" ") for k in range(count)]
