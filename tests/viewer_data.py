"""Test helper: the viewer's packed series (report/viewer.py _packed) unpacked as viewer.js
unpacks them: one list a frame, None where missing."""

from __future__ import annotations

import base64
import zlib

import numpy as np


def unpacked(packed: dict) -> list[list[int | None]]:
    frames, per_frame = packed["frames"], packed["per_frame"]
    planar = np.frombuffer(zlib.decompress(base64.b64decode(packed["deflate_b64"])), np.uint8)
    count = frames * per_frame
    steps = planar[:count].astype(np.uint16) | (planar[count:].astype(np.uint16) << 8)
    values = np.cumsum(steps.view(np.int16).reshape(frames, per_frame), axis=0, dtype=np.int16)
    bits = np.unpackbits(np.frombuffer(base64.b64decode(packed["missing_b64"]), np.uint8))
    missing = bits[:count].reshape(frames, per_frame).astype(bool)
    return [
        [None if m else int(v) for v, m in zip(row, mrow, strict=True)]
        for row, mrow in zip(values.tolist(), missing.tolist(), strict=True)
    ]
