"""The fast paths of the IK engine give what the plain ones give: the Levenberg-Marquardt loop
in C against the NumPy loop, the process pool against one process, and the per-frame
bookkeeping against the NumPy calls it replaces."""

from __future__ import annotations

import dataclasses
import io

import numpy as np
import pytest
from ik_trials import small_trial

from roofing_pipeline.ik import chunks as chunks_module
from roofing_pipeline.ik import solver as solver_module
from roofing_pipeline.ik import track_native
from roofing_pipeline.ik.flags import FrameFlag
from roofing_pipeline.ik.pose import (
    _unwrap_frame_by_frame,
    unwrap_columns,
)
from roofing_pipeline.ik.text import format_lines
from roofing_pipeline.ik.track import ChunkResult
from roofing_pipeline.ik.track_native import RmsHistory
from roofing_pipeline.ik.trial import solve_trial


@pytest.fixture(scope="module")
def trial():
    return small_trial()


def test_c_loop_matches_the_numpy_loop(trial, monkeypatch):
    problem, markers = trial
    native = solve_trial(problem, markers, workers=1).result
    plain_init = solver_module.FrameSolver.__init__

    def numpy_loop(self, p):
        plain_init(self, p)
        self._native = None

    monkeypatch.setattr(solver_module.FrameSolver, "__init__", numpy_loop)
    monkeypatch.setattr(chunks_module, "_TRACKER", [None, None])  # no tracker made before
    plain = solve_trial(problem, markers, workers=1).result
    # Only the order of the sums differs: measured 1.4e-14 rad on the 6000-frame OpenSim
    # bench trial, 6e-14 on scripts/bench_ik.py's.
    assert np.nanmax(np.abs(native.coordinates - plain.coordinates)) < 1e-10
    np.testing.assert_array_equal(native.iterations, plain.iterations)
    np.testing.assert_array_equal(native.flags, plain.flags)


# Each case makes one of the C loop's tests decide often (re-solves by a jump of the angles,
# by the RMS against its running median and its 1 cm floor, by outlying markers every
# retry_every frames), so that a rule the C loop spells differently shows.
TRACKING_CASES = {
    "defaults": ({}, 0.0),
    "angle jumps": ({"jump_deg": 7.0}, 0.0),
    "rms jumps": ({"error_jump_factor": 1.1}, 0.007),
    "outliers": ({"retry_every": 2, "high_error_m": 0.012, "restart_error_factor": 1.5}, 0.004),
}


@pytest.mark.parametrize("case", TRACKING_CASES)
def test_c_tracking_equals_the_python_tracking(trial, case, monkeypatch):
    """Warm frames solved in C give what TrialTracker's Python path gives, bit for bit; the
    frames that need more (cold starts, re-solves) go back to Python."""
    problem, markers = trial
    overrides, noise_m = TRACKING_CASES[case]
    settings = dataclasses.replace(problem.settings, cold_restarts=2, **overrides)
    problem = dataclasses.replace(problem, settings=settings)
    rng = np.random.default_rng(8)
    positions = markers.positions_m + rng.normal(
        scale=noise_m or 1e-9, size=markers.positions_m.shape
    )
    positions[[33, 47]] = positions[[33, 47]][:, [1, 0, *range(2, problem.n_markers)]]
    positions[50:53, 7] += 0.3
    markers = dataclasses.replace(markers, positions_m=positions)
    warm = []
    solve = track_native.NativeTracking.solve

    def counted(self, *args):
        found = solve(self, *args)
        warm.append(found.done)
        return found

    monkeypatch.setattr(track_native.NativeTracking, "solve", counted)
    in_c = solve_trial(problem, markers, workers=1).result
    monkeypatch.setattr(track_native.NativeTracking, "bind", classmethod(lambda *a: None))
    monkeypatch.setattr(chunks_module, "_TRACKER", [None, None])
    in_python = solve_trial(problem, markers, workers=1).result
    resolved = (in_c.flags & FrameFlag.RESOLVED) > 0
    assert resolved.sum() >= 2 and sum(warm) >= 10, (resolved.sum(), sum(warm))  # both paths
    for name in ChunkResult.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(in_c, name), getattr(in_python, name), name)


def test_running_median_is_numpy_median_over_the_window():
    rng = np.random.default_rng(2)
    values = rng.choice([0.01, 0.02, 0.03], size=300) + rng.normal(scale=1e-3, size=300)
    values[[40, 41, 200]] = np.nan
    running = RmsHistory(25)
    for k, value in enumerate(values):
        running.append(float(value))
        window = values[max(0, k - 24) : k + 1]
        expected = np.median(window)
        assert running.median() == expected or (np.isnan(expected) and np.isnan(running.median()))


def test_unwrap_for_the_chunk_equals_the_frame_by_frame_rule():
    rng = np.random.default_rng(4)
    for case in range(100):
        F = int(rng.integers(1, 50))
        angles = np.cumsum(rng.normal(scale=[0.1, 1.0, 3.0][case % 3], size=(F, 3)), axis=0)
        coords = np.column_stack([rng.normal(size=F), (angles + np.pi) % (2 * np.pi) - np.pi])
        coords[rng.random(F) < 0.2, 2] = np.nan
        previous = None if case % 4 == 0 else rng.normal(scale=5.0, size=3)
        columns = np.array([1, 2, 3])
        fast, fast_last = unwrap_columns(coords, columns, previous)
        slow, slow_last = _unwrap_frame_by_frame(coords, columns, previous)
        np.testing.assert_array_equal(fast, slow)
        assert (fast_last is None) == (slow_last is None)
        if fast_last is not None:
            np.testing.assert_array_equal(fast_last, slow_last)


def test_text_rows_are_what_savetxt_writes():
    rng = np.random.default_rng(6)
    rows = rng.normal(size=(40, 7)) * 10.0 ** rng.integers(-9, 9, size=(40, 7))
    rows[3, 2], rows[5, 0] = np.nan, -np.inf
    numpy_ = io.StringIO()
    np.savetxt(numpy_, rows, delimiter="\t", fmt="%.8g")
    lines = format_lines(rows)
    assert len(lines) == 40 and "".join(lines) == numpy_.getvalue()
    assert len(format_lines(np.zeros((0, 7)))) == 0
