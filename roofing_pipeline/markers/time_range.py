"""The frames a time range picks: one function, with OpenSim's rules to plug in.

Ranges are in seconds on the trial's own clock (MarkerTrajectories.time_s: a TRC's Time
column, 0 at a C3D's first frame). A rule maps (times, start, end) to the first frame and
the frame after the last; OpenSim 4.6's tools differ:

- `nearest_rows`: the IK tool (InverseKinematicsTool::run): the row nearest each end of the
  range, a tie going to the later row (TimeSeriesTable::getNearestRowIndexForTime).
- `enclosing_rows`: the ScaleTool (MarkerData::findFrameRange, which the ModelScaler's
  measurements average over): the last row at or before the start to the first row at or
  after the end (the first / last row when there is none).
- `within_rows`: the rows inside the range, ends included (TimeSeriesTable::averageRow, the
  MarkerPlacer's static pose).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from roofing_pipeline.errors import MarkerError

FrameRule = Callable[[np.ndarray, float, float], tuple[int, int]]

# Times are start + k / rate in floating point and ranges are typed decimals: 2.0 + 20 / 60
# is 2.3333333333333335. OpenSim compares exactly, on the times its parser made of the file's
# text; a nanosecond of slack keeps a range typed as a sample's time on that sample.
TIME_TOLERANCE_S = 1e-9


def nearest_rows(time_s: np.ndarray, start_s: float, end_s: float) -> tuple[int, int]:
    """[first, stop) from the row nearest start_s to the row nearest end_s (ties: the later
    row), as OpenSim's IK tool picks its frames; times (s) increasing."""
    return _nearest(time_s, start_s), _nearest(time_s, end_s) + 1


def _nearest(time_s: np.ndarray, t: float) -> int:
    after = int(np.searchsorted(time_s, t - TIME_TOLERANCE_S, side="left"))
    if after >= len(time_s):
        return len(time_s) - 1
    if after == 0:
        return 0
    before = after - 1
    return after if time_s[after] - t <= t - time_s[before] + TIME_TOLERANCE_S else before


def enclosing_rows(time_s: np.ndarray, start_s: float, end_s: float) -> tuple[int, int]:
    """[first, stop) from the last row at or before start_s (else the first row) to the
    first row at or after end_s (else the last), as MarkerData::findFrameRange (ScaleTool)."""
    at_or_before = np.flatnonzero(time_s <= start_s + TIME_TOLERANCE_S)
    first = int(at_or_before[-1]) if len(at_or_before) else 0
    at_or_after = np.flatnonzero(time_s[first:] >= end_s - TIME_TOLERANCE_S)
    last = first + int(at_or_after[0]) if len(at_or_after) else len(time_s) - 1
    return first, last + 1


def within_rows(time_s: np.ndarray, start_s: float, end_s: float) -> tuple[int, int]:
    """[first, stop) of the rows with start_s <= t <= end_s, as TimeSeriesTable::averageRow
    (empty when no row is inside)."""
    first = int(np.searchsorted(time_s, start_s - TIME_TOLERANCE_S, side="left"))
    stop = int(np.searchsorted(time_s, end_s + TIME_TOLERANCE_S, side="right"))
    return first, max(first, stop)


def frames_in_range(
    time_s: np.ndarray,
    range_s: tuple[float, float],
    *,
    rule: FrameRule = nearest_rows,
    clip: bool = False,
    source: str = "",
) -> tuple[int, int]:
    """[start, stop) of the frames `rule` picks for range_s = (start, end) (s, on the
    trial's clock `time_s`, increasing). clip: narrow a range past the trial's ends to them,
    as OpenSim's tools do; otherwise an end more than half a sample period outside the trial
    is an error. MarkerError naming `source` for a reversed, infinite or empty range."""
    a, b = (float(v) for v in range_s)
    where = f"{source}: " if source else ""
    times = np.asarray(time_s, dtype=float)
    if not len(times):
        raise MarkerError(f"{where}no frames to pick from")
    half = 0.5 * float(np.median(np.diff(times))) if len(times) > 1 else 0.0
    t0, t1 = float(times[0]), float(times[-1])
    if not (np.isfinite(a) and np.isfinite(b)):
        raise MarkerError(f"{where}time range {a:g}-{b:g} s is not a range of finite times")
    if a > b:
        raise MarkerError(
            f"{where}time range {a:g}-{b:g} s is reversed: the start must come before the end"
        )
    if clip:
        a, b = min(max(a, t0), t1), min(max(b, t0), t1)
    elif a < t0 - half - TIME_TOLERANCE_S or b > t1 + half + TIME_TOLERANCE_S:
        raise MarkerError(
            f"{where}time range {a:g}-{b:g} s is outside the trial ({t0:.4g}-{t1:.4g} s)"
        )
    start, stop = rule(times, a, b)
    if stop <= start:
        raise MarkerError(f"{where}time range {a:g}-{b:g} s holds no frame")
    return start, stop
