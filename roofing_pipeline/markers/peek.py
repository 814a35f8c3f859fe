"""A trial's frame count from its header alone, to plan work before reading it (a hint)."""

from __future__ import annotations

from pathlib import Path

from roofing_pipeline.errors import InputFileError
from roofing_pipeline.markers.c3d_bytes import read_c3d_header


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
