"""Low-pass filtering on valid runs, and the data checks (jumps, sparse markers, L/R swaps)."""

from __future__ import annotations

import numpy as np
import pytest

from roofing_pipeline.errors import MarkerError
from roofing_pipeline.markers.checks import (
    check_jumps,
    check_left_right,
    check_markers,
    check_presence,
    left_right_pairs,
)
from roofing_pipeline.markers.filtering import lowpass, min_run_length, short_runs
from roofing_pipeline.markers.io import read_markers
from roofing_pipeline.markers.trajectories import MarkerTrajectories

RATE = 200.0


def _signal(n=600, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE
    slow = 0.1 * np.sin(2 * np.pi * 1.0 * t)
    fast = 0.01 * np.sin(2 * np.pi * 40.0 * t + rng.uniform(0, 6))
    xyz = np.stack([slow + fast, slow * 0 + 1.0 + fast, 0.5 + slow], axis=1)
    return MarkerTrajectories(("A",), xyz[:, None], RATE), slow


def test_lowpass_removes_noise_without_lag():
    m, slow = _signal()
    out = lowpass(m, cutoff_hz=6.0)
    inner = slice(100, 500)
    # The 40 Hz component is gone and the 1 Hz one is kept in phase (zero lag).
    assert np.max(np.abs(out.positions_m[inner, 0, 0] - slow[inner])) < 1e-3
    assert np.max(np.abs(out.positions_m[inner, 0, 1] - 1.0)) < 1e-3
    assert np.max(np.abs(m.positions_m[inner, 0, 0] - slow[inner])) > 5e-3
    assert out.filled is m.filled or np.array_equal(out.filled, m.filled)


def test_lowpass_keeps_gaps_and_leaves_short_runs():
    m, _ = _signal()
    p = m.positions_m.copy()
    p[200:210] = np.nan
    p[220:230] = np.nan  # a 10-sample run between two gaps: too short to filter
    m = m.replace(positions_m=p)
    out = lowpass(m, cutoff_hz=6.0)
    np.testing.assert_array_equal(out.valid, m.valid)
    np.testing.assert_array_equal(out.positions_m[210:220], m.positions_m[210:220])
    assert not np.allclose(out.positions_m[:200], m.positions_m[:200])
    assert short_runs(m) == 1
    assert min_run_length(4) == 16


def test_lowpass_cutoff_must_be_below_nyquist():
    m, _ = _signal()
    with pytest.raises(MarkerError, match="Nyquist frequency 100 Hz"):
        lowpass(m, cutoff_hz=100.0)


def test_lowpass_false_cleans_as_no_cutoff_does():
    from roofing_pipeline.markers.cleaning import CleanSettings, clean_markers

    m, _ = _signal()
    off = clean_markers(m, settings=CleanSettings(lowpass=False))
    none = clean_markers(m, settings=CleanSettings(lowpass_hz=None))
    on = clean_markers(m, settings=CleanSettings())
    np.testing.assert_array_equal(off.markers.positions_m, none.markers.positions_m)
    assert off.report.settings == none.report.settings and off.report.settings.lowpass_hz is None
    assert not np.allclose(on.markers.positions_m, off.markers.positions_m)


def test_a_lowpass_flag_overrides_a_session_files_lowpass_false():
    import argparse

    from roofing_pipeline.cli.arguments import clean_from_flags
    from roofing_pipeline.markers.cleaning import CleanSettings, clean_markers

    m, _ = _signal()
    session = CleanSettings(lowpass=False)
    flags = argparse.Namespace(max_gap_s=None, no_lowpass=False, lowpass_hz=30.0)
    clean, origins = clean_from_flags(session, flags, {})
    assert clean_markers(m, settings=clean).report.settings.lowpass_hz == 30.0
    assert origins == {"clean.lowpass_hz": "--lowpass-hz"}


def _record(labels, xyz, rate=100.0):
    return MarkerTrajectories(tuple(labels), xyz, rate, first_frame=11)


def test_jump_and_speed_limits():
    t = np.arange(50) / 100.0
    xyz = np.stack([t, 0 * t, 0 * t + 1], axis=1)[:, None].repeat(2, axis=1)
    xyz[20, 1, 0] += 0.5  # a ghost for one frame: jumps in and out
    (warning,) = check_jumps(_record(["A", "B"], xyz))
    assert (warning.kind, warning.markers, warning.frames) == ("jump", ("B",), (31, 32))
    assert warning.value == pytest.approx(0.5, abs=0.02)
    # 30 m/s at 1000 Hz is 3 cm per frame: under 0.2 m but over 20 m/s.
    fast = np.stack([0.03 * np.arange(10), np.zeros(10), np.ones(10)], axis=1)[:, None]
    assert check_jumps(_record(["A"], fast, rate=1000.0))[0].frames[:2] == (12, 13)
    assert check_jumps(_record(["A"], fast, rate=1000.0), max_speed_m_s=40.0) == []


def test_sparse_markers():
    xyz = np.ones((100, 2, 3))
    xyz[5:, 0] = np.nan  # present in 5 % of the frames
    xyz[50:, 1] = np.nan
    (warning,) = check_presence(_record(["A", "B"], xyz))
    assert (warning.kind, warning.markers, warning.value) == ("sparse", ("A",), 0.05)


def test_left_right_pairs():
    labels = ("LASI", "RASI", "L.ASIS", "R.ASIS", "RBAK", "LKNE", "C7", "RKNE", "L_HEEL")
    assert left_right_pairs(labels) == [("LASI", "RASI"), ("L.ASIS", "R.ASIS"), ("LKNE", "RKNE")]


@pytest.mark.parametrize("name", ["pycgm/Movement_trial.c3d", "ktk/kinematics_tennis_serve.c3d"])
def test_no_left_right_warning_on_real_data_and_injected_swaps_found(real_data, name):
    m = read_markers(real_data / name)
    assert check_left_right(m) == []
    i, j = m.index("LASI"), m.index("RASI")
    # Swapped labels from frame 100 to 149, tracked continuously.
    p = m.positions_m.copy()
    p[100:150, [i, j]] = p[100:150, [j, i]]
    (w,) = check_left_right(m.replace(positions_m=p))
    assert w.markers == ("LASI", "RASI")
    # Frames 100-149 have the flipped order; at 150 the labels trade places back.
    assert set(w.frames) == {m.first_frame + k for k in range(100, 151)}
    # Swapped after a gap: no consecutive frames show it, the lateral order does.
    p[95:100, [i, j]] = np.nan
    (w,) = check_left_right(m.replace(positions_m=p))
    assert m.first_frame + 120 in w.frames


def test_check_markers_on_clean_real_walk_has_no_warnings(real_data):
    assert check_markers(read_markers(real_data / "pycgm" / "Movement_trial.c3d")) == ()
