"""Track a trial: per-frame solves with warm starts, cold starts and local-minimum re-solves."""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.ik.branches import canonical_branch
from roofing_pipeline.ik.core import IKProblem
from roofing_pipeline.ik.flags import FrameFlag
from roofing_pipeline.ik.solver import FramePose, FrameSolution, FrameSolver
from roofing_pipeline.rotations import kabsch


@dataclass(frozen=True)
class ChunkResult:
    """Solved frames of one chunk.

    p_lab_root_m: (F, 3); R_lab_root: (F, 3, 3); coordinates: (F, n) free coordinates (rad
    or m); NaN where not solved.
    marker_errors_m: (F, M) distance model-measured (m), NaN where the marker was missing.
    model_markers_m: (F, M, 3) model marker positions at the solved pose, in the lab (m),
        missing markers included (what predicts them); NaN where not solved.
    flags: (F,) FrameFlag bits; iterations: (F,) LM iterations spent (re-solves included).
    restarts: (F,) random limb restarts tried (the last resort of a cold start).
    """

    p_lab_root_m: np.ndarray
    R_lab_root: np.ndarray
    coordinates: np.ndarray
    marker_errors_m: np.ndarray
    model_markers_m: np.ndarray
    flags: np.ndarray
    iterations: np.ndarray
    restarts: np.ndarray


def frame_weights(problem: IKProblem, valid: np.ndarray, filled: np.ndarray) -> np.ndarray:
    """(F, M) sqrt of per-frame marker weights: 0 where missing, reduced where gap-filled."""
    factor = np.where(filled, problem.settings.filled_weight_factor, 1.0)
    return np.sqrt(problem.weights[None, :] * factor * valid)


def cold_start(problem: IKProblem, targets_m: np.ndarray, present: np.ndarray) -> FramePose | None:
    """Root pose from the root markers by a rigid fit, coordinates at the default pose."""
    root = present & problem.root_marker_mask
    if root.sum() < max(problem.settings.min_root_markers, 3):
        return None
    R, t = kabsch(problem.offsets_in_joint_m[:, root].T, targets_m[root])
    return FramePose(p_lab_root_m=t, R_lab_root=R, coordinates=problem.start.copy())


def _marker_errors(solution: FrameSolution, targets, sqrt_w) -> np.ndarray:
    # np.linalg.norm(axis=1) spelled out (the same sums), without its per-call overhead
    d = solution.model_points_m - targets
    err = np.sqrt(np.add.reduce(d * d, axis=1))
    err[~(sqrt_w > 0)] = np.nan
    return err


def _rms(errors: np.ndarray) -> float:
    """sqrt(np.nanmean(errors**2)), the same sums at a fraction of nanmean's overhead."""
    missing = np.isnan(errors)
    squares = errors * errors
    squares[missing] = 0.0
    return float(np.sqrt(squares.sum() / (errors.size - np.count_nonzero(missing))))


def _outliers(errors: np.ndarray, high_error_m: float, factor: float) -> np.ndarray:
    """(M,) markers fitted badly enough to suggest a wrong branch: above the high-error line
    and `factor` times the frame's median error. A model that fits every marker a few cm off
    (a real subject) is not a wrong branch; a limb turned inside out is."""
    high = errors > high_error_m  # a missing marker (NaN) counts as 0, as nan_to_num has it
    if high_error_m < 0:
        high |= np.isnan(errors)
    if not high.any():  # most frames: no need for the median
        return high
    e = np.where(np.isnan(errors), 0.0, errors)
    return high & (e > factor * np.nanmedian(errors))


class _SegmentCheck:
    """Whether a segment that carries weighted markers has none this frame (a marker of
    weight 0, such as a video keypoint kept in the set, determines nothing)."""

    def __init__(self, problem: IKProblem) -> None:
        segs = np.array(problem.marker_segments)
        weighted = problem.weights > 0
        names = sorted(set(segs[weighted]))
        # (segments, M): the weighted markers of each segment
        self._markers = np.array([(segs == n) & weighted for n in names]).reshape(-1, len(segs))
        self._last: tuple[bytes, bool] = (b"", False)

    def missing(self, present: np.ndarray) -> bool:
        key = present.tobytes()  # markers come and go rarely: remember the last answer
        if key != self._last[0]:
            self._last = (key, not (self._markers & present).any(axis=1).all())
        return self._last[1]


class _RunningMedian:
    """np.median of the last `size` values, kept sorted as they come (NaN-aware like it)."""

    def __init__(self, size: int) -> None:
        self._window: deque[float] = deque()
        self._sorted: list[float] = []
        self._size = size
        self._nans = 0

    def __len__(self) -> int:
        return len(self._window)

    def append(self, value: float) -> None:
        if len(self._window) == self._size:
            old = self._window.popleft()
            if math.isnan(old):
                self._nans -= 1
            else:
                del self._sorted[bisect.bisect_left(self._sorted, old)]
        self._window.append(value)
        if math.isnan(value):
            self._nans += 1
        else:
            bisect.insort(self._sorted, value)

    def median(self) -> float:
        values, n = self._sorted, len(self._sorted)
        if self._nans:
            return math.nan
        return values[n // 2] if n % 2 else (values[n // 2 - 1] + values[n // 2]) / 2


class TrialTracker:
    """Solves consecutive frames of one trial, keeping the warm-start state between chunks."""

    def __init__(self, problem: IKProblem) -> None:
        self.problem = problem
        self.solver = FrameSolver(problem)
        # Cold starts keep every coordinate within its range, clamped or not: from the default
        # pose (OpenSim's arms out, near an Euler singularity) unclamped angles otherwise
        # wander off by whole turns before the markers pull them back.
        ranged = dataclasses.replace(
            problem,
            lower=np.maximum(problem.lower, problem.sample_lower),
            upper=np.minimum(problem.upper, problem.sample_upper),
        )
        self.cold_solver = FrameSolver(ranged)
        self.previous: FramePose | None = None
        self.before_previous: FramePose | None = None
        self._rms_history = _RunningMedian(25)
        self._segments = _SegmentCheck(problem)
        self._rotational = np.flatnonzero(problem.rotational)
        self._rms_of: tuple[np.ndarray | None, float] = (None, 0.0)
        self._stages = list(problem.stages)
        self._frames_since_retry = 0
        self.restarts = 0  # random restarts tried for the frame being solved

    def cold_solve(self, targets, sqrt_w, present) -> FrameSolution | None:
        """Solve from scratch, proximal segments first, so distal markers cannot drag a limb
        into a wrong branch before its proximal joints are in place."""
        pose = cold_start(self.problem, targets, present)
        if pose is None:
            return None
        iters = self.problem.settings.first_frame_iterations
        solution = None
        for stage in self._stages:
            solution = self.cold_solver.solve(targets, sqrt_w * stage, pose, max_iterations=iters)
            pose = solution.pose
        solution = self.cold_solver.solve(targets, sqrt_w, pose, max_iterations=iters)
        return self._canonical(self._restart_if_stuck(solution, targets, sqrt_w))

    def _canonical(self, solution: FrameSolution) -> FrameSolution:
        """The same pose with three-rotation joints in their canonical Euler branch."""
        prob = self.problem
        coordinates = canonical_branch(
            solution.pose.coordinates, prob.euler_triples, prob.sample_lower, prob.sample_upper
        )
        if np.array_equal(coordinates, solution.pose.coordinates):
            return solution
        pose = dataclasses.replace(solution.pose, coordinates=coordinates)
        return dataclasses.replace(solution, pose=pose)

    def _restart_if_stuck(self, solution: FrameSolution, targets, sqrt_w) -> FrameSolution:
        """Random restarts of the joints moving the badly fitted markers, best kept.

        A cold start can land in a wrong branch of a limb (a shoulder turned inside out fits
        its markers badly); restarting only that limb's joints finds the right one. The
        generator is seeded identically every time, so results never depend on chunking.
        """
        s = self.problem.settings
        errors = _marker_errors(solution, targets, sqrt_w)
        bad = _outliers(errors, s.high_error_m, s.restart_error_factor)
        if not bad.any() or s.cold_restarts == 0:
            return solution
        _, J, _, _ = self.solver.evaluate(solution.pose, targets.T, sqrt_w)
        rows = J[: 3 * len(errors)].reshape(len(errors), 3, -1)
        joints = np.abs(rows[bad, :, 6:]).sum(axis=(0, 1)) > 0
        rng = np.random.default_rng(0)
        lower, upper = self.problem.sample_lower, self.problem.sample_upper
        best = solution
        for _ in range(s.cold_restarts):
            self.restarts += 1
            coordinates = best.pose.coordinates.copy()
            coordinates[joints] = rng.uniform(lower[joints], upper[joints])
            start = dataclasses.replace(best.pose, coordinates=coordinates)
            trial = self.cold_solver.solve(
                targets, sqrt_w, start, max_iterations=s.first_frame_iterations
            )
            if trial.cost < best.cost:
                best = trial
            if not _outliers(_marker_errors(best, targets, sqrt_w), s.high_error_m,
                             s.restart_error_factor).any():  # fmt: skip
                break
        return best

    def _rms(self, errors: np.ndarray) -> float:
        """_rms(errors), remembered for the last array (a frame asks twice)."""
        if errors is not self._rms_of[0]:
            self._rms_of = (errors, _rms(errors))
        return self._rms_of[1]

    def _looks_like_local_minimum(self, solution: FrameSolution, errors: np.ndarray) -> bool:
        s = self.problem.settings
        rms = self._rms(errors)
        if self.previous is not None:
            rot = self._rotational
            step = np.abs(solution.pose.coordinates[rot] - self.previous.coordinates[rot])
            if math.degrees(step.max(initial=0.0)) > s.jump_deg:  # as np.rad2deg
                return True
        if len(self._rms_history) >= 5:
            median = self._rms_history.median()
            if rms > s.error_jump_factor * median and rms > 0.01:
                return True
        # A limb fitted far worse than the rest may be a wrong branch the warm start drifted
        # into; retry it, but not every frame (a truly bad marker would make that costly).
        odd = _outliers(errors, s.high_error_m, s.restart_error_factor).any()
        return bool(odd and self._frames_since_retry >= s.retry_every)

    def solve_frame(self, targets, sqrt_w, filled_any: bool):
        """One frame: returns (solution or None, errors (M,), flags, iterations).

        A warm frame needs `min_root_markers` on the root segment (with two, the hips and the
        lumbar joint tie the pelvis to the thigh and trunk markers); a cold start (first
        frame, after unsolved frames) needs three, for the rigid fit of the root.
        """
        s = self.problem.settings
        self.restarts = 0
        present = sqrt_w > 0
        flags = FrameFlag.FILLED_MARKERS if filled_any else FrameFlag.NONE
        n_root = np.count_nonzero(present & self.problem.root_marker_mask)
        solution = None
        if n_root >= s.min_root_markers and self.previous is not None:
            solution, errors, iterations, flags = self._warm(targets, sqrt_w, present, flags)
        elif n_root >= s.min_root_markers:
            solution = self.cold_solve(targets, sqrt_w, present)
            if solution is not None:
                errors = _marker_errors(solution, targets, sqrt_w)
                iterations = solution.iterations
        if solution is None:
            self.previous = self.before_previous = None
            return None, np.full(len(sqrt_w), np.nan), flags | FrameFlag.NOT_SOLVED, 0
        if not solution.converged:
            flags |= FrameFlag.NOT_CONVERGED
        if np.fmax.reduce(errors) > s.high_error_m:  # nanmax, without its overhead
            flags |= FrameFlag.HIGH_ERROR
        if self._segments.missing(present):
            flags |= FrameFlag.UNDERDETERMINED
        self._rms_history.append(self._rms(errors))
        self.before_previous, self.previous = self.previous, solution.pose
        return solution, errors, flags, iterations

    def _extrapolated(self) -> FramePose | None:
        """The pose the last two frames' motion leads to (coordinates and root position;
        rotation of the last frame), or None without two previous frames."""
        if self.previous is None or self.before_previous is None:
            return None
        a, b = self.before_previous, self.previous
        prob = self.problem
        coordinates = np.clip(2 * b.coordinates - a.coordinates, prob.lower, prob.upper)
        return FramePose(2 * b.p_lab_root_m - a.p_lab_root_m, b.R_lab_root, coordinates)

    def _warm(self, targets, sqrt_w, present, flags):
        """Solve from the previous frame; when that looks like a local minimum, solve again
        from the neighbours' motion, then from a cold start (its random limb restarts last):
        (solution, its marker errors (M,), iterations, flags)."""
        s = self.problem.settings
        solution = self.solver.solve(
            targets, sqrt_w, self.previous, max_iterations=s.max_iterations
        )
        iterations = solution.iterations
        errors = _marker_errors(solution, targets, sqrt_w)
        self._frames_since_retry += 1
        if not self._looks_like_local_minimum(solution, errors):
            return solution, errors, iterations, flags
        self._frames_since_retry = 0
        flags |= FrameFlag.RESOLVED
        start = self._extrapolated()
        if start is not None:
            moved = self.solver.solve(targets, sqrt_w, start, max_iterations=s.max_iterations)
            iterations += moved.iterations
            if moved.cost < solution.cost:
                solution, errors = moved, _marker_errors(moved, targets, sqrt_w)
            if not self._looks_like_local_minimum(solution, errors):
                return solution, errors, iterations, flags
        retry = self.cold_solve(targets, sqrt_w, present)
        if retry is not None:
            iterations += retry.iterations
            if retry.cost < solution.cost:
                solution, errors = retry, _marker_errors(retry, targets, sqrt_w)
        return solution, errors, iterations, flags

    def solve_chunk(
        self, targets_m: np.ndarray, sqrt_w: np.ndarray, filled: np.ndarray, progress=None
    ) -> ChunkResult:
        """Frames of a chunk in order. targets_m (F, M, 3) m; sqrt_w, filled (F, M)."""
        F, M = sqrt_w.shape
        n = self.problem.n_coordinates
        out = ChunkResult(
            p_lab_root_m=np.full((F, 3), np.nan),
            R_lab_root=np.full((F, 3, 3), np.nan),
            coordinates=np.full((F, n), np.nan),
            marker_errors_m=np.full((F, M), np.nan),
            model_markers_m=np.full((F, M, 3), np.nan),
            flags=np.zeros(F, dtype=np.uint16),
            iterations=np.zeros(F, dtype=np.int32),
            restarts=np.zeros(F, dtype=np.int32),
        )
        filled_any = (filled & (sqrt_w > 0)).any(axis=1)
        for f in range(F):
            solution, errors, flags, iters = self.solve_frame(
                targets_m[f], sqrt_w[f], bool(filled_any[f])
            )
            if solution is not None:
                out.p_lab_root_m[f] = solution.pose.p_lab_root_m
                out.R_lab_root[f] = solution.pose.R_lab_root
                out.coordinates[f] = solution.pose.coordinates
                out.model_markers_m[f] = solution.model_points_m
            out.marker_errors_m[f] = errors
            out.flags[f] = int(flags)
            out.iterations[f] = iters
            out.restarts[f] = self.restarts
            if progress is not None:
                progress(1)
        return out
