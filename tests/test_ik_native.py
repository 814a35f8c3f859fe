"""The fast paths of the IK engine give what the plain ones give: the Levenberg-Marquardt loop
in C against the NumPy loop, the process pool against one process, and the per-frame
bookkeeping against the NumPy calls it replaces."""

from __future__ import annotations

import dataclasses
import io
import pickle
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest

from roofing_pipeline.ik import solver as solver_module
from roofing_pipeline.ik import track_native
from roofing_pipeline.ik import trial as trial_module
from roofing_pipeline.ik.flags import FrameFlag
from roofing_pipeline.ik.pose import (
    _unwrap_frame_by_frame,
    coordinate_rotational,
    pose_maker,
    pose_outputs,
    unwrap_columns,
)
from roofing_pipeline.ik.pose_maker import ChunkOutputMaker
from roofing_pipeline.ik.problem import build_ik_problem
from roofing_pipeline.ik.text import format_lines, mot_rows
from roofing_pipeline.ik.track import ChunkResult
from roofing_pipeline.ik.track_native import RmsHistory
from roofing_pipeline.ik.trial import solve_trial
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.markerset_io import load_markerset
from roofing_pipeline.model.scaling import model_marker_positions


@pytest.fixture(scope="module")
def trial():
    """60 frames of a smooth random motion with 3 mm noise and a gap, hamner2010 markers."""
    human = build_human_model()
    markerset = load_markerset("hamner2010", model=human)
    problem = build_ik_problem(human, markerset)
    rng = np.random.default_rng(5)
    lower, upper = human.joint_limits_rad()
    q0 = human.neutral_q(p_lab_pelvis_m=np.array([0.2, -0.1, 0.95]))
    q0[7:] = np.clip(rng.uniform(-0.3, 0.3, human.n_joints), lower, upper)
    q1 = q0.copy()
    q1[7:] = np.clip(q0[7:] + rng.uniform(-0.4, 0.4, human.n_joints), lower, upper)
    positions = []
    for t in np.linspace(0.0, 1.0, 60):
        at = model_marker_positions(human, markerset, q0 + (q1 - q0) * t)
        positions.append(np.stack([at[n] for n in problem.marker_names]))
    positions = np.array(positions) + rng.normal(scale=0.003, size=(60, problem.n_markers, 3))
    positions[20:26, 5] = np.nan
    markers = MarkerTrajectories(problem.marker_names, positions, rate_hz=100.0)
    small = dataclasses.replace(
        problem, settings=dataclasses.replace(problem.settings, chunk_frames=20)
    )
    return small, markers


def test_c_loop_matches_the_numpy_loop(trial, monkeypatch):
    problem, markers = trial
    native = solve_trial(problem, markers, workers=1).result
    plain_init = solver_module.FrameSolver.__init__

    def numpy_loop(self, p):
        plain_init(self, p)
        self._native = None

    monkeypatch.setattr(solver_module.FrameSolver, "__init__", numpy_loop)
    monkeypatch.setattr(trial_module, "_TRACKER", [None, None])  # no tracker made before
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
    monkeypatch.setattr(trial_module, "_TRACKER", [None, None])
    in_python = solve_trial(problem, markers, workers=1).result
    resolved = (in_c.flags & FrameFlag.RESOLVED) > 0
    assert resolved.sum() >= 2 and sum(warm) >= 10, (resolved.sum(), sum(warm))  # both paths
    for name in ChunkResult.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(in_c, name), getattr(in_python, name), name)


@pytest.mark.parametrize("workers", [2, 3])
def test_pool_gives_what_one_process_gives(trial, workers, monkeypatch):
    problem, markers = trial
    pooled = dataclasses.replace(
        problem,
        settings=dataclasses.replace(problem.settings, min_parallel_frames=0, chunk_frames=3),
    )
    one = solve_trial(pooled, markers, workers=1).result
    # This process solves chunks too (all of them if it is quick enough while the workers
    # start, half a second): slowed to 0.1 s a chunk here, so that the workers get some of
    # the 20 chunks.
    here = []
    plain = trial_module._solve

    def slow(problem, chunk):
        here.append(chunk.start)
        time.sleep(0.1)
        return plain(problem, chunk)

    monkeypatch.setattr(trial_module, "_solve", slow)
    many = solve_trial(pooled, markers, workers=workers).result
    assert 0 < len(here) < 20
    for name in ("coordinates", "R_lab_root", "marker_errors_m", "flags", "iterations"):
        np.testing.assert_array_equal(getattr(one, name), getattr(many, name))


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


def test_a_workers_warnings_are_raised_again_in_the_caller(monkeypatch):
    """A chunk solved in a worker carries its warnings back; collecting it raises them here,
    under this process's filters (pytest's warnings-as-errors included)."""
    import concurrent.futures as cf
    import warnings

    def warns(problem, chunk):
        warnings.warn(f"chunk {chunk} of {problem}", UserWarning, stacklevel=1)
        return "result"

    then = lambda chunk, result: (chunk, len(result))  # noqa: E731
    monkeypatch.setattr(trial_module, "_WORKER", {"token": "T", "problem": "P", "then": then})
    monkeypatch.setattr(trial_module, "_solve", warns)
    future = cf.Future()
    future.set_result(trial_module._solve_in_worker("T", b"", "C"))  # what the pool hands back
    with pytest.warns(UserWarning, match="chunk C of P"):
        chunk = SimpleNamespace(start=7)  # the pending chunk: only its first frame is read
        assert trial_module._collect((chunk, future), None) == (7, "result", ("C", 6))


def test_a_worker_loads_no_heavy_module(trial, tmp_path):
    """A pool worker starts, unpickles the problem and the pose outputs' maker, solves a
    chunk and makes its outputs without SciPy, CasADi or Pinocchio (their imports were most
    of a worker's start-up, 0.6 s of 1 s), and its outputs are those made here."""
    problem, markers = trial
    human = build_human_model()
    poses = pose_maker(human)
    assert poses.worker_safe
    rotational = coordinate_rotational(human)
    maker = ChunkOutputMaker(
        poses, rotational, np.array([k.hinge for k in human.definition.keypoints])
    )
    job = tmp_path / "job.pkl"
    job.write_bytes(pickle.dumps((problem, maker, markers)))
    out = tmp_path / "out.pkl"
    script = (
        "import pickle, sys\n"
        "from roofing_pipeline.ik import trial\n"
        f"problem, maker, markers = pickle.loads(open({str(job)!r}, 'rb').read())\n"
        "trial._start_worker()\n"
        "chunk = next(trial.iter_chunks(problem, markers))\n"
        "(result, made), _ = trial._solve_in_worker('t', pickle.dumps((problem, maker)), chunk)\n"
        f"open({str(out)!r}, 'wb').write(pickle.dumps((chunk, result, made)))\n"
        "heavy = ('scipy', 'casadi', 'pinocchio', 'h5py', 'matplotlib', 'cv2')\n"
        "print(sorted({m.split('.')[0] for m in sys.modules} & set(heavy)))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True, timeout=120
    )
    assert done.stdout.strip() == "[]", done.stdout + done.stderr
    chunk, result, made = pickle.loads(out.read_bytes())
    here = pose_outputs(human, result)
    assert np.isfinite(made.pose.keypoints_lab_m).all()
    for name in ("q", "coordinates"):  # float64, as stored
        np.testing.assert_array_equal(getattr(made.pose, name), getattr(here, name), name)
    for name in ("keypoints_lab_m", "local_rotations"):  # float32, as stored
        value = getattr(made.pose, name)
        assert value.dtype == np.float32
        np.testing.assert_array_equal(value, getattr(here, name).astype(np.float32), name)
    mot = mot_rows(chunk.time_s, rotational, here.coordinates)
    assert "".join(made.mot_lines) == "".join(format_lines(mot))
    assert len(made.sto_lines) == len(chunk.time_s) == len(made.rotations.quat_wxyz)
