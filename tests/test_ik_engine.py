"""The IK engine on exact data: Jacobian, convergence, bounds, missing markers, flags."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from roofing_pipeline.errors import SolverError
from roofing_pipeline.ik.flags import FrameFlag
from roofing_pipeline.ik.problem import build_ik_problem
from roofing_pipeline.ik.solver import FramePose, FrameSolver
from roofing_pipeline.ik.track import TrialTracker
from roofing_pipeline.ik.trial import solve_trial
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.markerset_io import load_markerset
from roofing_pipeline.model.scaling import model_marker_positions
from roofing_pipeline.rotations import exp_so3


@pytest.fixture(scope="module")
def setup():
    human = build_human_model()
    markerset = load_markerset("hamner2010", model=human)
    return human, markerset, build_ik_problem(human, markerset)


def _pose(q: np.ndarray) -> FramePose:
    return FramePose(q[:3].copy(), pin.Quaternion(q[3:7]).toRotationMatrix(), q[7:].copy())


def _random_q(human, rng, scale=0.4):
    """Random angles within the limits, lumbar and thoracic equal (as the IK prior assumes)."""
    lower, upper = human.joint_limits_rad()
    q = human.neutral_q(p_lab_pelvis_m=np.array([0.3, -0.2, 0.95]))
    q[7:] = np.clip(rng.uniform(-scale, scale, human.n_joints), lower, upper)
    names = human.joint_names
    for axis in ("Z", "X"):
        i, j = names.index(f"middle_lumbar_{axis}"), names.index(f"middle_thoracic_{axis}")
        value = np.clip(q[7 + i], max(lower[i], lower[j]), min(upper[i], upper[j]))
        q[7 + i] = q[7 + j] = value
    return q


def _targets(human, markerset, problem, q):
    positions = model_marker_positions(human, markerset, q)
    return np.stack([positions[n] for n in problem.marker_names])


def test_jacobian_matches_finite_differences(setup):
    human, markerset, problem = setup
    rng = np.random.default_rng(3)
    q = _random_q(human, rng)
    pose = _pose(q)
    targets = _targets(human, markerset, problem, q) + rng.normal(
        scale=0.01, size=(problem.n_markers, 3)
    )
    solver = FrameSolver(problem)
    sqrt_w = np.sqrt(problem.weights)
    r0, J, _, _ = solver.evaluate(pose, targets.T, sqrt_w)
    eps = 1e-7
    numeric = np.zeros_like(J)
    for i in range(J.shape[1]):
        dx = np.zeros(J.shape[1])
        dx[i] = eps
        moved = FramePose(
            pose.p_lab_root_m + dx[:3],
            pose.R_lab_root @ exp_so3(dx[3:6]),
            pose.coordinates + dx[6:],
        )
        numeric[:, i] = (solver.evaluate(moved, targets.T, sqrt_w)[0] - r0) / eps
    assert np.abs(numeric - J).max() < 1e-5


def test_exact_markers_recover_the_configuration(setup):
    human, markerset, problem = setup
    rng = np.random.default_rng(7)
    solver = FrameSolver(problem)
    worst = 0.0
    for _ in range(5):
        q = _random_q(human, rng)
        start = _random_q(human, rng, scale=0.05)
        start[:3] = q[:3] + 0.05
        sol = solver.solve(
            _targets(human, markerset, problem, q),
            np.sqrt(problem.weights),
            _pose(start),
            max_iterations=300,
        )
        worst = max(worst, float(np.abs(sol.pose.coordinates - q[7:]).max()))
    assert np.rad2deg(worst) < 0.05


def test_solution_respects_joint_limits(setup):
    human, markerset, problem = setup
    q = human.neutral_q(p_lab_pelvis_m=np.array([0.0, 0.0, 1.0]))
    knee = human.joint_names.index("right_knee_Z")
    targets = _targets(human, markerset, problem, q)
    # Push the right-shank markers forward: only a knee hyperextension (below 0) could fit them.
    for k, name in enumerate(problem.marker_names):
        if markerset.marker(name).body in ("right_lowerleg", "right_foot"):
            targets[k, 0] -= 0.15
    sol = FrameSolver(problem).solve(
        targets, np.sqrt(problem.weights), _pose(q), max_iterations=200
    )
    assert sol.pose.coordinates[knee] >= problem.lower[knee] - 1e-12
    assert np.all(sol.pose.coordinates >= problem.lower - 1e-12)
    assert np.all(sol.pose.coordinates <= problem.upper + 1e-12)


def _trial(human, markerset, problem, n_frames=40):
    rng = np.random.default_rng(11)
    q0, q1 = _random_q(human, rng, 0.3), _random_q(human, rng, 0.3)
    qs = [q0 + (q1 - q0) * t for t in np.linspace(0, 1, n_frames)]
    for q in qs:
        q[3:7] = q0[3:7]
    positions = np.stack([_targets(human, markerset, problem, q) for q in qs])
    return MarkerTrajectories(problem.marker_names, positions, rate_hz=100.0), np.array(qs)


def test_missing_root_markers_flag_not_solved_and_missing_segment_underdetermined(setup):
    human, markerset, problem = setup
    markers, qs = _trial(human, markerset, problem)
    positions = markers.positions_m.copy()
    root = [k for k, n in enumerate(problem.marker_names) if problem.root_marker_mask[k]]
    positions[10, root] = np.nan
    hand = [
        k for k, n in enumerate(problem.marker_names) if markerset.marker(n).body == "left_hand"
    ]
    positions[20:23, hand] = np.nan
    result = solve_trial(problem, markers.replace(positions_m=positions), workers=1).result
    assert result.flags[10] & FrameFlag.NOT_SOLVED
    assert np.isnan(result.coordinates[10]).all()
    assert all(result.flags[f] & FrameFlag.UNDERDETERMINED for f in (20, 21, 22))
    assert not result.flags[5] & (FrameFlag.NOT_SOLVED | FrameFlag.UNDERDETERMINED)
    clean = result.flags == 0
    assert clean.sum() >= 30
    assert np.rad2deg(np.abs(result.coordinates[clean] - qs[clean, 7:]).max()) < 0.05


def test_results_do_not_depend_on_the_number_of_workers(setup):
    human, markerset, problem = setup
    markers, _ = _trial(human, markerset, problem, n_frames=30)
    small = dataclasses.replace(
        problem, settings=dataclasses.replace(problem.settings, chunk_frames=10)
    )
    one = solve_trial(small, markers, workers=1).result
    two = solve_trial(small, markers, workers=2).result
    np.testing.assert_array_equal(one.coordinates, two.coordinates)


def test_trial_without_shared_markers_is_an_error(setup):
    _, _, problem = setup
    markers = MarkerTrajectories(("A", "B"), np.zeros((3, 2, 3)), rate_hz=100.0)
    with pytest.raises(SolverError, match="no marker shares a name"):
        solve_trial(problem, markers, workers=1)


def test_local_minimum_is_detected_and_resolved(setup):
    human, markerset, problem = setup
    markers, qs = _trial(human, markerset, problem, n_frames=3)
    tracker = TrialTracker(problem)
    sqrt_w = np.sqrt(problem.weights)
    tracker.solve_frame(markers.positions_m[0], sqrt_w, False)
    # A warm start far from the truth (arms flipped) must be caught and re-solved cold.
    bad = qs[1].copy()
    bad[7:] = np.clip(bad[7:] + 1.2, problem.lower, problem.upper)
    tracker.previous = _pose(bad)
    _, errors, flags, _ = tracker.solve_frame(markers.positions_m[1], sqrt_w, False)
    assert flags & FrameFlag.RESOLVED
    assert np.nanmax(errors) < 1e-3


def test_restarts_stop_once_they_stop_helping(setup):
    """A marker far from where any pose puts it (0.3 m off) is an outlier that no branch
    fixes: the restarts stop after `restart_patience` fruitless ones, not all of them."""
    human, markerset, problem = setup
    markers, _ = _trial(human, markerset, problem, n_frames=1)
    targets = markers.positions_m[0].copy()
    segments = problem.marker_segments
    hand = next(k for k, s in enumerate(segments) if "hand" in s or "forearm" in s)
    targets[hand] += np.array([0.3, 0.0, 0.0])
    sqrt_w = np.sqrt(problem.weights)
    present = np.ones(problem.n_markers, bool)
    counts = {}
    for patience in (2, 4, 12):
        settings = dataclasses.replace(problem.settings, restart_patience=patience)
        tracker = TrialTracker(dataclasses.replace(problem, settings=settings))
        tracker.restarts = 0
        tracker.cold_solve(targets, sqrt_w, present)
        counts[patience] = tracker.restarts
    assert counts == {2: 2, 4: 4, 12: 12}, counts
