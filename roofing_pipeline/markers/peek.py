"""What a marker file says of itself before its frames are read: a C3D's frame count (a hint
to plan work), its rate and its subjects."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from roofing_pipeline.errors import InputFileError
from roofing_pipeline.markers.c3d_bytes import parameter_records, parameter_values, read_c3d_header
from roofing_pipeline.markers.c3d_checks import char_values
from roofing_pipeline.markers.c3d_open import head_bytes
from roofing_pipeline.markers.labels import split_subject


@dataclass(frozen=True)
class C3dPeek:
    """A C3D's header and parameters, read without its frames (nor ezc3d).

    rate_hz: POINT:RATE (Hz), None when absent. subjects: SUBJECTS:NAMES, else the distinct
    `Subject:` prefixes of POINT:LABELS (Vicon Nexus writes both), in file order.
    processing: the PROCESSING group's numbers, {NAME in capitals: value} (Nexus: the
    subject's Bodymass, kg, Height, mm, ...), stored as float32 and given back as the
    shortest decimal that is that float32 (84.7, not 84.69999694824219).
    labels: POINT:LABELS then LABELS2, LABELS3, ... (more than 255 points), each without its
    `Subject:` prefix, in file order: every point, markers or not.
    """

    path: Path
    rate_hz: float | None
    subjects: tuple[str, ...]
    processing: Mapping[str, float] = field(default_factory=dict)
    labels: tuple[str, ...] = ()


def peek_c3d(path: str | Path) -> C3dPeek:
    """The rate and subjects of a C3D from its parameter section; InputFileError naming the
    file when it is no C3D (the header's checks)."""
    path = Path(path)
    header = read_c3d_header(path)
    blob = head_bytes(path, header)
    records = {(r.group, r.name): r for r in parameter_records(blob, endian=header.endian)}
    rate = records.get(("POINT", "RATE"))
    rate_hz = None
    if rate is not None and rate.type_code == 4 and rate.n_elements >= 1:
        value = float(parameter_values(blob, rate, endian=header.endian)[0])
        rate_hz = value if value > 0 else None
    names = records.get(("SUBJECTS", "NAMES"))
    subjects = (
        [s.strip() for s in char_values(blob, names)] if names and names.type_code == -1 else []
    )
    split = [split_subject(v) for v in _point_labels(blob, records)]
    if not any(subjects):
        subjects = [prefix for prefix, _ in split]
    processing = {
        name: float(str(np.float32(parameter_values(blob, r, endian=header.endian)[0])))
        for (group, name), r in records.items()
        if group == "PROCESSING" and r.type_code == 4 and r.n_elements == 1
    }
    labels = tuple(name for _, name in split)
    subjects = tuple(dict.fromkeys(s for s in subjects if s))
    return C3dPeek(path, rate_hz, subjects, processing, labels)


def _point_labels(blob: bytes, records) -> list[str]:
    """POINT:LABELS, LABELS2, LABELS3, ... as written (the C3D user guide's continuation)."""
    values: list[str] = []
    for k in range(1, 100):
        record = records.get(("POINT", "LABELS" if k == 1 else f"LABELS{k}"))
        if record is None or record.type_code != -1:
            break
        values += char_values(blob, record)
    return values


def frame_count_hint(path: str | Path) -> int | None:
    """Frames a C3D or TRC file says it holds, read from its first bytes; None when unsure.

    Only a hint for planning (starting worker processes early): the C3D header's 16-bit
    frame numbers do not hold long trials, and nothing here is checked against the data.
    """
    path = Path(path)
    if path.suffix.lower() == ".c3d":
        try:
            header = read_c3d_header(path)  # the reader's own checks and byte order
        except InputFileError:
            return None
        frames = header.last_frame - header.first_frame + 1
        return frames if frames > 0 else None
    try:
        with path.open("rb") as fh:
            head = fh.read(4096)
    except OSError:
        return None
    if path.suffix.lower() == ".trc":
        lines = head.decode("latin-1").splitlines()
        if len(lines) > 2:
            keys, values = lines[1].split("\t"), lines[2].split("\t")
            if "NumFrames" in keys and len(values) == len(keys):
                text = values[keys.index("NumFrames")].strip()
                return int(text) if text.isdigit() else None
    return None
