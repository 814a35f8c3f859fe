"""Choose and check the static window of a static trial."""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.markers.time_range import FrameRule, enclosing_rows, frames_in_range
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.model.definition import SetupWindow

STILLEST = "the stillest second"


@dataclass(frozen=True)
class StaticWindow:
    """Frames [start, stop) used as the static pose, and how still they were.

    mean_speed_m_s: marker speed averaged over markers and frames of the window.
    max_std_m: the largest per-marker positional standard deviation in the window.
    worst_marker: the marker with that deviation.
    start_time_s, end_time_s: times of its first and last frames (s, the trial's clock).
    source: where the window came from (--time-range, a setup's time range, the stillest
        second), as the report says it.
    """

    start: int
    stop: int
    mean_speed_m_s: float
    max_std_m: float
    worst_marker: str
    start_time_s: float = 0.0
    end_time_s: float = 0.0
    source: str = STILLEST


# Speed given to a frame pair without any marker in both: no window prefers it, and unlike
# inf it keeps the running sums finite (inf - inf would make argmin pick a NaN window).
_NO_SPEED_M_S = 1e6


def _speeds(markers: MarkerTrajectories) -> np.ndarray:
    """Mean marker speed between consecutive frames (m/s), NaN where no marker is in both."""
    v = np.linalg.norm(np.diff(markers.positions_m, axis=0), axis=2) * markers.rate_hz
    valid = np.isfinite(v)
    count = valid.sum(axis=1)
    total = np.where(valid, v, 0.0).sum(axis=1)
    return np.divide(total, count, out=np.full(len(v), np.nan), where=count > 0)


def find_static_window(
    markers: MarkerTrajectories,
    *,
    window_s: float = 1.0,
    time_range_s: tuple[float, float] | None = None,
    rule: FrameRule = enclosing_rows,
    clip: bool = False,
) -> StaticWindow:
    """The `window_s` with the least marker motion, or the frames `rule` picks for
    `time_range_s` (s, on the trial's clock: a TRC starting at 2 s and (2.5, 3.5) give the
    frames at 2.5-3.5 s); the default rule is OpenSim's ScaleTool's (markers.time_range)."""
    F = markers.n_frames
    if time_range_s is not None:
        start, stop = frames_in_range(
            markers.time_s,
            time_range_s,
            rule=rule,
            clip=clip,
            source=markers.metadata.source_file,
        )
    else:
        n = min(F, max(2, round(window_s * markers.rate_hz)))
        speed = np.nan_to_num(_speeds(markers), nan=_NO_SPEED_M_S) if F > 1 else np.zeros(1)
        if F <= n:
            start = 0
        else:
            csum = np.concatenate([[0.0], np.cumsum(speed)])
            start = int(np.argmin(csum[n - 1 :] - csum[: len(csum) - n + 1]))
        stop = start + n
    return describe_window(markers, start, stop)


def choose_window(
    markers: MarkerTrajectories,
    *,
    time_range_s: tuple[float, float] | None,
    setup: SetupWindow | None,
    rule: FrameRule,
    tool: str,
) -> StaticWindow:
    """The static frames of one step of scaling: those of `time_range_s` (--time-range,
    s on the trial's clock), else those of the setup's time range when the static is the
    setup's own marker file (as OpenSim's ScaleTool uses it, clipped to the trial), else the
    stillest second. rule: OpenSim's frame rule of that step; tool: its name, for `source`."""
    if time_range_s is not None:
        window = find_static_window(markers, time_range_s=time_range_s, rule=rule)
        return dataclasses.replace(window, source="--time-range")
    if setup is not None and setup.applies_to(markers.metadata.source_file):
        window = find_static_window(markers, time_range_s=setup.time_range_s, rule=rule, clip=True)
        a, b = setup.time_range_s
        return dataclasses.replace(window, source=f"the {tool}'s time range {a:g}-{b:g} s")
    return find_static_window(markers)


def describe_window(markers: MarkerTrajectories, start: int, stop: int) -> StaticWindow:
    """Motion statistics of frames [start, stop)."""
    part = markers.positions_m[start:stop]
    speeds = _speeds(markers.slice_frames(start, stop)) if stop - start > 1 else np.zeros(1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN markers are reported elsewhere
        std = np.linalg.norm(np.nanstd(part, axis=0), axis=1)
    worst = int(np.nanargmax(np.nan_to_num(std, nan=-1.0)))
    time_s = markers.time_s
    return StaticWindow(
        start=start,
        stop=stop,
        mean_speed_m_s=float(np.nanmean(speeds)) if np.isfinite(speeds).any() else 0.0,
        max_std_m=float(np.nan_to_num(std[worst])),
        worst_marker=markers.labels[worst],
        start_time_s=float(time_s[start]),
        end_time_s=float(time_s[stop - 1]),
    )


def check_still(markers: MarkerTrajectories, window: StaticWindow, *, max_std_m: float = 0.015):
    """Warn when the 'static' window moves: a marker's 3D deviation (norm of its per-axis
    standard deviations) over `max_std_m`; quiet standing with soft tissue stays under ~12 mm."""
    if window.max_std_m > max_std_m:
        warnings.warn(
            f"{markers.metadata.source_file}: the static trial moves: marker "
            f"{window.worst_marker} deviates {window.max_std_m * 1000:.1f} mm (limit "
            f"{max_std_m * 1000:.0f} mm) in frames {window.start}-{window.stop - 1}",
            stacklevel=2,
        )


def mean_pose(markers: MarkerTrajectories, window: StaticWindow) -> np.ndarray:
    """(M, 3) NaN-aware time average of the window (NaN for markers never seen in it)."""
    part = markers.positions_m[window.start : window.stop]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(part, axis=0)
