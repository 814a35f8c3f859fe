"""The trial's own clock: a TRC's Time column kept from reading to every output, C3D at 0 as
OpenSim reads it, and time ranges picked on that clock by OpenSim's rules."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from conftest import SHARED

from roofing_pipeline.errors import MarkerError
from roofing_pipeline.markers.io import read_markers, write_markers
from roofing_pipeline.markers.time_range import (
    enclosing_rows,
    frames_in_range,
    nearest_rows,
    within_rows,
)
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.subject.static import find_static_window

RATE_HZ = 60.0


def _trial(start_s: float = 2.0, frames: int = 150) -> MarkerTrajectories:
    rng = np.random.default_rng(4)
    standing = np.array([[0, 0, 1.0], [0, 0, 0.1], [0, 0.2, 1.5]])
    xyz = rng.normal(size=(frames, 3, 3)) * 0.01 + standing
    return MarkerTrajectories(("A", "B", "C"), xyz, RATE_HZ, start_time_s=start_s)


def _trc_with_times(path, times: list[float]) -> None:
    rows = "".join(f"{k + 1}\t{t}\t1.0\t2.0\t3.0\t\n" for k, t in enumerate(times))
    path.write_text(
        "PathFileType\t4\t(X/Y/Z)\tt.trc\n"
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\n"
        f"100\t100\t{len(times)}\t1\tmm\n"
        "Frame#\tTime\tA\t\t\n\t\tX1\tY1\tZ1\n\n" + rows
    )


def test_a_trc_starting_at_two_seconds_keeps_its_clock_through_write_and_slice(tmp_path):
    markers = _trial()
    path = write_markers(markers, tmp_path / "late.trc")
    first_row = path.read_text().splitlines()[6].split("\t")
    assert first_row[:2] == ["1", "2"]
    back = read_markers(path)
    assert back.start_time_s == pytest.approx(2.0, abs=1e-12)
    np.testing.assert_allclose(back.time_s, 2.0 + np.arange(150) / RATE_HZ, atol=1e-9)
    part = back.slice_frames(30, 90)
    assert part.time_s[0] == pytest.approx(2.5, abs=1e-12)
    assert part.first_frame == 31
    np.testing.assert_allclose(part.time_s, back.time_s[30:90], atol=1e-12)


def test_a_time_column_off_its_data_rate_warns_once_naming_the_file(tmp_path):
    good = tmp_path / "ms.trc"
    # Printed to the millisecond (as OpenSim's example trials): within the slack, no warning.
    _trc_with_times(good, [round(1.5 + k / 100, 3) for k in range(20)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_markers(good).start_time_s == pytest.approx(1.5)
    bad = tmp_path / "dropped.trc"
    times = [1.5 + k / 100 for k in range(20)]
    del times[7]  # a dropped row: every later row is a period off
    _trc_with_times(bad, times)
    with pytest.warns(UserWarning) as caught:
        markers = read_markers(bad)
    messages = [str(w.message) for w in caught if "Time column" in str(w.message)]
    assert len(messages) == 1 and str(bad) in messages[0] and "100 Hz" in messages[0]
    assert markers.start_time_s == pytest.approx(1.5)


def test_a_c3d_starts_at_zero_whatever_its_first_frame_and_writing_a_late_one_warns(tmp_path):
    markers = _trial().replace(first_frame=200)
    with pytest.warns(UserWarning, match=r"keeps no start time .* started at 2 s"):
        path = write_markers(markers, tmp_path / "late.c3d")
    back = read_markers(path)
    assert back.first_frame == 200
    assert back.start_time_s == 0.0 and back.time_s[1] == pytest.approx(1 / RATE_HZ)


def test_opensim_frame_rules_on_a_clock_that_starts_at_two_seconds():
    t = 2.0 + np.arange(120) / RATE_HZ
    # On sample times the three rules agree: 2.5 s is row 30, 3.5 s row 90.
    for rule in (nearest_rows, enclosing_rows, within_rows):
        assert frames_in_range(t, (2.5, 3.5), rule=rule) == (30, 91)
    # Between samples they differ. 2.51 s lies between rows 30 (2.5) and 31 (2.5167).
    assert frames_in_range(t, (2.51, 3.49), rule=nearest_rows) == (31, 90)
    assert frames_in_range(t, (2.51, 3.49), rule=enclosing_rows) == (30, 91)
    assert frames_in_range(t, (2.51, 3.49), rule=within_rows) == (31, 90)
    # A tie goes to the later row (TimeSeriesTable::getNearestRowIndexForTime).
    assert nearest_rows(t, 2.5 + 0.5 / RATE_HZ, 2.6) == (31, 37)


def test_a_range_off_the_clock_is_an_error_unless_clipped_as_opensim_does():
    t = 2.0 + np.arange(120) / RATE_HZ
    with pytest.raises(MarkerError, match=r"late\.trc: time range 0.5-1.5 s is outside the trial"):
        frames_in_range(t, (0.5, 1.5), source="late.trc")
    with pytest.raises(MarkerError, match="is reversed: the start must come before the end"):
        frames_in_range(t, (3.0, 2.5))
    with pytest.raises(MarkerError, match="holds no frame"):
        frames_in_range(t, (2.505, 2.51), rule=within_rows)
    assert frames_in_range(t, (0.0, 100.0), clip=True) == (0, 120)
    assert frames_in_range(t, (0.0, 2.5), clip=True, rule=enclosing_rows) == (0, 31)


def test_scale_s_time_range_is_on_the_static_s_clock():
    static = _trial()
    window = find_static_window(static, time_range_s=(2.5, 3.5))
    assert (window.start, window.stop) == (30, 91)
    assert window.start_time_s == pytest.approx(2.5) and window.end_time_s == pytest.approx(3.5)
    # The ScaleTool's rule by default: the frames enclosing a range between samples.
    assert (find_static_window(static, time_range_s=(2.51, 3.49)).start) == 30
    with pytest.raises(MarkerError, match="outside the trial"):
        find_static_window(static, time_range_s=(0.5, 1.5))  # would be right on a 0-s clock


def test_a_time_column_printed_to_the_millisecond_is_kept_as_written(tmp_path):
    """Gait2354's walking trial: 60 Hz with times printed to 1 ms (0.417, 0.433, ...), which
    OpenSim's tools keep as they are: so does the record, through slicing and writing."""
    trial = read_markers(SHARED / "opensim" / "gait2354" / "subject01_walk1.trc", lab_up="Y")
    column = np.loadtxt(
        (SHARED / "opensim" / "gait2354" / "subject01_walk1.trc").read_text().splitlines()[6:],
        usecols=1,
    )
    np.testing.assert_array_equal(trial.time_s, column)
    assert trial.time_s[25] == 0.417 and trial.start_time_s == 0.0
    part = trial.slice_frames(24, 97)
    assert part.start_time_s == 0.4 and part.time_s[-1] == 1.6
    out = write_markers(part, tmp_path / "part.trc")
    np.testing.assert_array_equal(read_markers(out).time_s, part.time_s)
