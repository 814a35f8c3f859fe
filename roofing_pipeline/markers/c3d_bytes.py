"""The raw C3D layout that ezc3d does not check: header, parameter records, byte order, stride.

Layout (C3D user guide): a 512-byte header of 16-bit words (floats at words 7-8, 11-12 and
153-188, characters at 189-197 and 199-234); a parameter section of records starting with a
4-byte header whose 4th byte is the processor type (84 Intel, 85 DEC, 86 MIPS big-endian);
then frames of 3D points (x, y, z, residual word each) followed by the frame's analog words,
all as float32 when the header scale is negative, int16 otherwise.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roofing_pipeline.errors import InputFileError

BLOCK = 512
C3D_KEY_BYTE = 0x50  # second byte of every C3D file
INTEL, DEC, MIPS = 84, 85, 86
PROCESSOR_ENDIAN = {INTEL: "<", DEC: "<", MIPS: ">"}  # DEC words are little-endian
# Header byte ranges by kind; everything else in the header is 16-bit words.
_HEADER_FLOATS = ((12, 16), (20, 24), (304, 376))
_HEADER_BYTES = ((0, 2), (376, 394), (396, 468))
WORD_BYTES = {-1: 1, 1: 1, 2: 2, 4: 4}  # parameter type code -> bytes per element


@dataclass(frozen=True)
class C3dHeader:
    """The header fields checked before ezc3d opens the file; frames as stored (1-based).

    endian: the file's byte order ("<" Intel/DEC, ">" MIPS/SGI).
    analog_words: analog samples per 3D frame, all channels (header word 3).
    scale: point scale (negative: float storage). size_bytes: the file's size.
    """

    n_points: int
    first_frame: int
    last_frame: int
    data_start_block: int
    endian: str = "<"
    analog_words: int = 0
    scale: float = -1.0
    size_bytes: int = 0


def read_c3d_header(path: str | Path) -> C3dHeader:
    """Read and sanity-check the C3D header and parameter-section extent of `path`."""
    path = Path(path)
    try:
        size = path.stat().st_size
        with path.open("rb") as f:
            head = f.read(BLOCK)
            if size == 0:
                raise InputFileError(path, "empty file (0 bytes)")
            if len(head) < 2 or head[1] != C3D_KEY_BYTE:
                raise InputFileError(path, "not a C3D file (byte 2 is not 0x50)")
            if len(head) < BLOCK:
                raise InputFileError(path, f"truncated C3D: {size} bytes, header needs 512")
            param_start = (head[0] - 1) * BLOCK
            f.seek(max(param_start, 0))
            param_head = f.read(4)
    except OSError as exc:
        raise InputFileError(path, f"cannot read: {exc.strerror or exc}") from exc
    if head[0] < 2 or len(param_head) < 4:
        raise InputFileError(path, "truncated or corrupt C3D: no parameter section")
    endian = PROCESSOR_ENDIAN.get(param_head[3])
    if endian is None:
        raise InputFileError(path, f"not a C3D file (unknown processor type {param_head[3]})")
    n_points, analog_words, first, last = struct.unpack(endian + "4H", head[2:10])
    (scale,) = struct.unpack(endian + "f", head[12:16])
    (data_start,) = struct.unpack(endian + "H", head[16:18])
    needed = max(param_start + param_head[2] * BLOCK, (data_start - 1) * BLOCK)
    if size < needed:
        raise InputFileError(
            path, f"truncated C3D: {size} bytes, header and parameters need {needed}"
        )
    return C3dHeader(n_points, first, last, data_start, endian, analog_words, scale, size)


@dataclass(frozen=True)
class ParameterRecord:
    """One parameter of the parameter section, located in the file's bytes.

    type_code: -1 char, 1 byte, 2 int16, 4 float32; dims as stored (first fastest).
    name_offset / data_offset: byte offsets in the file of the name and of the value.
    """

    group: str
    name: str
    type_code: int
    dims: tuple[int, ...]
    name_offset: int
    data_offset: int

    @property
    def n_elements(self) -> int:
        return int(np.prod(self.dims)) if self.dims else 1

    @property
    def data_end(self) -> int:
        return self.data_offset + self.n_elements * WORD_BYTES[self.type_code]


def _walk_records(blob: bytes, start: int, end: int, endian: str):
    """Yield (group_id, name, name_offset, after_name, next_record) for each record."""
    pos = start + 4
    while pos + 2 <= end:
        n_chars = abs(struct.unpack("b", blob[pos : pos + 1])[0])
        if n_chars == 0:
            return
        record_id = struct.unpack("b", blob[pos + 1 : pos + 2])[0]
        name = blob[pos + 2 : pos + 2 + n_chars].decode("latin-1")
        after = pos + 2 + n_chars
        if after + 2 > end:
            return
        (offset,) = struct.unpack(endian + "h", blob[after : after + 2])
        yield record_id, name, pos + 2, after, (after + offset if offset > 0 else None)
        if offset <= 0:
            return
        pos = after + offset


def parameter_records(blob: bytes, *, endian: str) -> list[ParameterRecord]:
    """The parameters of a whole C3D file's bytes (malformed tails are ignored).

    endian: "<" or ">", the file's byte order (PROCESSOR_ENDIAN of its processor byte).
    """
    start = (blob[0] - 1) * BLOCK
    end = min(len(blob), start + blob[start + 2] * BLOCK)
    groups: dict[int, str] = {}
    params: list[tuple[int, str, int, int]] = []
    for record_id, name, name_offset, after, _ in _walk_records(blob, start, end, endian):
        if record_id < 0:
            groups[-record_id] = name.upper()
        else:
            params.append((record_id, name.upper(), name_offset, after))
    records = []
    for group_id, name, name_offset, after in params:
        type_code = struct.unpack("b", blob[after + 2 : after + 3])[0]
        if type_code not in WORD_BYTES:
            continue
        n_dims = blob[after + 3]
        dims = tuple(blob[after + 4 : after + 4 + n_dims])
        group = groups.get(group_id, f"group {group_id}")
        records.append(
            ParameterRecord(group, name, type_code, dims, name_offset, after + 4 + n_dims)
        )
    return records


def parameter_values(blob: bytes, record: ParameterRecord, *, endian: str) -> np.ndarray:
    """A numeric parameter's values, flattened (int16 or float32 by its type)."""
    kind = {1: "i1", 2: "i2", 4: "f4"}[record.type_code]
    dtype = np.dtype(kind).newbyteorder(endian) if kind != "i1" else np.dtype(kind)
    return np.frombuffer(blob, dtype=dtype, count=record.n_elements, offset=record.data_offset)


def _swap(buf: bytearray, start: int, end: int, width: int) -> None:
    """Reverse the byte order of each `width`-byte word in buf[start:end], in place."""
    end = start + (end - start) // width * width
    if width == 1 or end <= start:
        return
    words = np.frombuffer(bytes(buf[start:end]), dtype=np.uint8).reshape(-1, width)
    buf[start:end] = words[:, ::-1].tobytes()


def swap_byte_order(blob: bytes, *, source_endian: str, processor: int) -> bytes:
    """A copy of a C3D file's bytes in the other byte order, its processor byte `processor`.

    source_endian: the byte order of `blob` ("<" or ">"). Header words, parameter offsets
    and numeric values, and every data word (float32 or int16 by the header scale) are
    swapped; characters are kept.
    """
    out = bytearray(blob)
    kinds = [(a, b, 4) for a, b in _HEADER_FLOATS] + [(a, b, 1) for a, b in _HEADER_BYTES]
    pos = 0
    for a, b, width in sorted(kinds):
        _swap(out, pos, a, 2)
        _swap(out, a, b, width)
        pos = b
    _swap(out, pos, BLOCK, 2)
    start = (blob[0] - 1) * BLOCK
    end = min(len(blob), start + blob[start + 2] * BLOCK)
    for _, _, _, after, _ in _walk_records(blob, start, end, source_endian):
        _swap(out, after, after + 2, 2)
    for record in parameter_records(blob, endian=source_endian):
        _swap(out, record.data_offset, record.data_end, WORD_BYTES[record.type_code])
    out[start + 3] = processor
    (scale,) = struct.unpack(source_endian + "f", blob[12:16])
    (data_start,) = struct.unpack(source_endian + "H", blob[16:18])
    _swap(out, (data_start - 1) * BLOCK, len(out), 4 if scale < 0 else 2)
    return bytes(out)


@dataclass(frozen=True)
class FrameLayout:
    """Words per frame: points (4 words each: x, y, z, residual) and analog words."""

    n_points: int
    analog_words: int

    @property
    def words(self) -> int:
        return 4 * self.n_points + self.analog_words


def fits(layout: FrameLayout, *, data_bytes: int, n_frames: int, word_bytes: int) -> bool:
    """Whether `n_frames` frames of `layout` fill the data section (padded to a block)."""
    needed = n_frames * layout.words * word_bytes
    return needed <= data_bytes < needed + BLOCK


def decode_points(
    blob: bytes, *, endian: str, layout: FrameLayout, data_offset: int, n_frames: int, scale: float
) -> tuple[np.ndarray, np.ndarray]:
    """ezc3d's (4, points, frames) coordinates and (1, points, frames) residuals, decoded
    with `layout`; residual -1 where the residual word is negative (invalid sample).

    scale: the header's point scale (negative for float storage; int16 values times |scale|).
    """
    kind = "f4" if scale < 0 else "i2"
    dtype = np.dtype(kind).newbyteorder(endian)
    count = n_frames * layout.words
    words = np.frombuffer(blob, dtype=dtype, count=count, offset=data_offset)
    frames = words.reshape(n_frames, layout.words)[:, : 4 * layout.n_points]
    values = frames.reshape(n_frames, layout.n_points, 4).astype(np.float64)
    xyz = values[..., :3] * (1.0 if scale < 0 else abs(scale))
    word = np.trunc(values[..., 3]).astype(np.int64)
    residuals = np.where(word < 0, -1.0, (word & 0xFF) * abs(scale))
    points = np.ones((4, layout.n_points, n_frames))
    points[:3] = xyz.transpose(2, 1, 0)
    return points, residuals.T[None]
