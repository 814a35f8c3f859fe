"""The frames `ik` solves: a --time-range, the IK setup's time range on its own trial, or all.

OpenSim's IK tool solves the rows nearest the ends of its setup's time range, clipped to the
trial (markers.time_range.nearest_rows). A subject imported with an IK setup keeps that range
with its marker file's name (model.toml [ik] setup_*): a trial of that name takes it as its
default, as OpenSim would; a trial of another name is solved whole. The trial is cleaned
whole (gap filling and low-pass see all of it), then cut to the window.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from roofing_pipeline.markers.cleaning import CleanResult
from roofing_pipeline.markers.gaps import GapFill
from roofing_pipeline.markers.time_range import frames_in_range, nearest_rows
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.model.definition import SetupWindow

WHOLE_TRIAL = "the whole trial"


@dataclass(frozen=True)
class SolveWindow:
    """Frames [start, stop) of the trial to solve, and where the range came from."""

    start: int
    stop: int
    source: str

    def as_dict(self, markers: MarkerTrajectories) -> dict:
        """The window for ik_report.json / ik.h5: frames, times (s, the trial's clock), source."""
        time_s = markers.time_s
        return {
            "start_frame": self.start,
            "stop_frame": self.stop,
            "start_time_s": float(time_s[self.start]),
            "end_time_s": float(time_s[self.stop - 1]),
            "source": self.source,
        }


def choose_solve_window(
    markers: MarkerTrajectories,
    trial_path: Path,
    *,
    time_range_s: tuple[float, float] | None,
    setup: SetupWindow | None,
) -> SolveWindow:
    """The frames to solve: `time_range_s` (s, the trial's clock; outside the trial is an
    error), else the setup's range when the trial is its marker file (clipped to the trial,
    as OpenSim clips it), else every frame."""
    source = str(trial_path)
    if time_range_s is not None:
        start, stop = frames_in_range(
            markers.time_s, time_range_s, rule=nearest_rows, source=source
        )
        return SolveWindow(start, stop, "--time-range")
    if setup is not None and setup.applies_to(trial_path):
        start, stop = frames_in_range(
            markers.time_s, setup.time_range_s, rule=nearest_rows, clip=True, source=source
        )
        a, b = setup.time_range_s
        return SolveWindow(start, stop, f"the IK setup's time range {a:g}-{b:g} s")
    return SolveWindow(0, markers.n_frames, WHOLE_TRIAL)


def _gap_in(gap: GapFill, first: int, stop: int, rate_hz: float) -> GapFill | None:
    """The part of a gap (frame numbers as stored) inside frames [first, stop), or None."""
    a, b = max(gap.start_frame, first), min(gap.start_frame + gap.length_frames, stop)
    if b <= a:
        return None
    if (a, b - a) == (gap.start_frame, gap.length_frames):
        return gap
    return dataclasses.replace(gap, start_frame=a, length_frames=b - a, length_s=(b - a) / rate_hz)


def cut_to_window(
    raw: MarkerTrajectories, cleaned: CleanResult, window: SolveWindow
) -> tuple[MarkerTrajectories, CleanResult]:
    """The raw and cleaned trials cut to the window; the cleaning's gaps cut alike."""
    if (window.start, window.stop) == (0, raw.n_frames):
        return raw, cleaned
    markers = cleaned.markers.slice_frames(window.start, window.stop)
    first, stop = markers.first_frame, markers.first_frame + markers.n_frames
    gaps = (_gap_in(g, first, stop, markers.rate_hz) for g in cleaned.report.gaps)
    report = dataclasses.replace(cleaned.report, gaps=tuple(g for g in gaps if g is not None))
    return raw.slice_frames(window.start, window.stop), CleanResult(markers, report)
