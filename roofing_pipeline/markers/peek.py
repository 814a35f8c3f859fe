"""A trial's frame count from its header alone, to plan work before reading it (a hint)."""

from __future__ import annotations

import struct
from pathlib import Path


def frame_count_hint(path: str | Path) -> int | None:
    """Frames a C3D or TRC file says it holds, read from its first bytes; None when unsure.

    Only a hint for planning (starting worker processes early): the C3D header's 16-bit
    frame numbers do not hold long trials, and nothing here is checked against the data.
    """
    path = Path(path)
    try:
        with path.open("rb") as fh:
            head = fh.read(4096)
    except OSError:
        return None
    suffix = path.suffix.lower()
    if suffix == ".c3d" and len(head) >= 12 and head[1] == 0x50:
        first, last = struct.unpack_from("<HH", head, 6)
        return last - first + 1 if last >= first else None
    if suffix == ".trc":
        lines = head.decode("latin-1").splitlines()
        if len(lines) > 2:
            keys, values = lines[1].split("\t"), lines[2].split("\t")
            if "NumFrames" in keys and len(values) == len(keys):
                text = values[keys.index("NumFrames")].strip()
                return int(text) if text.isdigit() else None
    return None
