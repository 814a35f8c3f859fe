"""Runs of consecutive frames: where a mask is True, grouped into ranges."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FrameRange:
    """Frames [start, stop) of a trial (0-based sample indices), and what happened in them.

    marker: the marker concerned ("" for the whole frame); peak_m: largest value in the range
    (metres, NaN when not a distance); note: free text (flag names, gap method).
    """

    start: int
    stop: int
    marker: str = ""
    peak_m: float = float("nan")
    note: str = ""

    @property
    def frames(self) -> int:
        return self.stop - self.start

    def to_dict(self, *, rate_hz: float, first_frame: int, start_time_s: float = 0.0) -> dict:
        """JSON-ready: sample indices, frame numbers as stored (first_frame + index), seconds
        on the trial's clock (start_time_s: the first sample's time, ik.h5 time_s[0])."""
        return {
            "marker": self.marker,
            "first_index": self.start,
            "last_index": self.stop - 1,
            "first_frame": first_frame + self.start,
            "last_frame": first_frame + self.stop - 1,
            "start_s": start_time_s + self.start / rate_hz,
            "end_s": start_time_s + (self.stop - 1) / rate_hz,
            "frames": self.frames,
            "peak_m": None if not np.isfinite(self.peak_m) else float(self.peak_m),
            "note": self.note,
        }


def runs(mask: np.ndarray, *, merge_frames: int = 0) -> list[tuple[int, int]]:
    """(start, stop) of the runs of True in a 1D mask; runs at most merge_frames apart join."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return []
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    out: list[tuple[int, int]] = []
    for start, stop in zip(edges[::2], edges[1::2], strict=True):
        if out and start - out[-1][1] <= merge_frames:
            out[-1] = (out[-1][0], int(stop))
        else:
            out.append((int(start), int(stop)))
    return out


def marker_ranges(
    mask: np.ndarray, values_m: np.ndarray, names, *, merge_frames: int = 0
) -> list[FrameRange]:
    """Ranges per marker where an (F, M) mask is True, with the peak of (F, M) values_m.

    Sorted by marker order, then time.
    """
    out = []
    for k, name in enumerate(names):
        for start, stop in runs(mask[:, k], merge_frames=merge_frames):
            peak = float(np.nanmax(values_m[start:stop, k], initial=-np.inf))
            out.append(FrameRange(start, stop, str(name), peak if np.isfinite(peak) else np.nan))
    return out
