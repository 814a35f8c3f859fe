"""Track a trial: per-frame solves with warm starts, cold starts and local-minimum re-solves."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.ik.branches import canonical_branch
from roofing_pipeline.ik.core import IKProblem
from roofing_pipeline.ik.flags import FrameFlag
from roofing_pipeline.ik.solver import FramePose, FrameSolution, FrameSolver
from roofing_pipeline.ik.track_native import NativeTracking, RmsHistory, WarmFrames
from roofing_pipeline.rotations import kabsch


@dataclass(frozen=True)
class ChunkResult:
    """Solved frames of one chunk.

    p_lab_root_m: (F, 3); R_lab_root: (F, 3, 3); coordinates: (F, n) free coordinates (rad
    or m); NaN where not solved.
    marker_errors_m: (F, M) distance model-measured (m), NaN where the marker was missing.
    model_markers_lab_m: (F, M, 3) the model's markers at the solution (lab, m), every
        marker of the set, missing ones included; NaN where not solved.
    flags: (F,) FrameFlag bits; iterations: (F,) LM iterations spent (re-solves included).
    restarts: (F,) random limb restarts tried (the last resort of a cold start).
    """

    p_lab_root_m: np.ndarray
    R_lab_root: np.ndarray
    coordinates: np.ndarray
    marker_errors_m: np.ndarray
    model_markers_lab_m: np.ndarray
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

    def missing_rows(self, present: np.ndarray) -> np.ndarray:
        """(F,) per row of present (F, M): some weighted segment has none of its markers."""
        return ~(present[:, None, :] & self._markers[None]).any(axis=2).all(axis=1)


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
        self._rms_history = RmsHistory(25)
        self._segments = _SegmentCheck(problem)
        self._rotational = np.flatnonzero(problem.rotational)
        self._rms_of: tuple[np.ndarray | None, float] = (None, 0.0)
        self._stages = list(problem.stages)
        self._native = NativeTracking.bind(problem, self.solver)
        self.restarts = 0  # random restarts tried for the frame being solved

    def reset(self) -> None:
        """Forget the previous frames: the next frame starts cold."""
        self.previous = self.before_previous = None
        self._rms_history = RmsHistory(len(self._rms_history.values))
        self._rms_of = (None, 0.0)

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
        best, fruitless = solution, 0
        for _ in range(s.cold_restarts):
            if fruitless >= s.restart_patience:
                break
            self.restarts += 1
            coordinates = best.pose.coordinates.copy()
            coordinates[joints] = rng.uniform(lower[joints], upper[joints])
            start = dataclasses.replace(best.pose, coordinates=coordinates)
            trial = self.cold_solver.solve(
                targets, sqrt_w, start, max_iterations=s.first_frame_iterations
            )
            fruitless = 0 if trial.cost < (1.0 - 1e-3) * best.cost else fruitless + 1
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
        return bool(odd and self._rms_history.frames_since_retry >= s.retry_every)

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
        quality = self._quality_flags(np.array([solution.converged]), errors[None], present[None])
        flags |= FrameFlag(int(quality[0]))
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
        (solution, its marker errors (M,), iterations, flags).

        A re-solve that outlying markers alone asked for stops after the neighbours' motion:
        the retry counter is reset before the second test, so outliers do not ask again. A
        marker that a model cannot follow (Plug-in Gait's shoulder markers on a model
        without a shoulder girdle: every frame of the pycgm trial) would otherwise cost a
        cold start with its random restarts every `retry_every` frames, for nothing; a
        wrong branch shows as a jump of the angles or of the RMS, which do go on to a cold
        start."""
        s = self.problem.settings
        solution = self.solver.solve(
            targets, sqrt_w, self.previous, max_iterations=s.max_iterations
        )
        iterations = solution.iterations
        errors = _marker_errors(solution, targets, sqrt_w)
        self._rms_history.frames_since_retry += 1
        if not self._looks_like_local_minimum(solution, errors):
            return solution, errors, iterations, flags
        self._rms_history.frames_since_retry = 0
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
        self, targets_m: np.ndarray, sqrt_w: np.ndarray, filled: np.ndarray
    ) -> ChunkResult:
        """Frames of a chunk in order. targets_m (F, M, 3) m; sqrt_w, filled (F, M)."""
        F, M = sqrt_w.shape
        n = self.problem.n_coordinates
        out = ChunkResult(
            p_lab_root_m=np.full((F, 3), np.nan),
            R_lab_root=np.full((F, 3, 3), np.nan),
            coordinates=np.full((F, n), np.nan),
            marker_errors_m=np.full((F, M), np.nan),
            model_markers_lab_m=np.full((F, M, 3), np.nan),
            flags=np.zeros(F, dtype=np.uint16),
            iterations=np.zeros(F, dtype=np.int32),
            restarts=np.zeros(F, dtype=np.int32),
        )
        arrays = {
            "targets_m": np.ascontiguousarray(targets_m, dtype=float),
            "sqrt_w": np.ascontiguousarray(sqrt_w, dtype=float),
            **{k: getattr(out, k) for k in ("p_lab_root_m", "R_lab_root", "coordinates")},
            "marker_errors_m": out.marker_errors_m,
            "model_markers_lab_m": out.model_markers_lab_m,
        }
        filled_any = (filled & (sqrt_w > 0)).any(axis=1)
        f = 0
        while f < F:
            if self._native is not None and self.previous is not None:
                warm = self._native.solve(f, arrays, self.previous, self._rms_history)
                self._take_warm(warm, out, filled_any, sqrt_w)
                f += warm.done
                if f == F:
                    break
                if warm.done and not np.array_equal(sqrt_w[f], sqrt_w[f - 1]):
                    continue  # new weights (a marker came or went): a new C batch
            self._solve_in_python(f, targets_m, sqrt_w, bool(filled_any[f]), out)
            f += 1
        return out

    def _solve_in_python(self, f: int, targets_m, sqrt_w, filled_any: bool, out) -> None:
        solution, errors, flags, iters = self.solve_frame(targets_m[f], sqrt_w[f], filled_any)
        if solution is not None:
            out.p_lab_root_m[f] = solution.pose.p_lab_root_m
            out.R_lab_root[f] = solution.pose.R_lab_root
            out.coordinates[f] = solution.pose.coordinates
            out.model_markers_lab_m[f] = solution.model_points_m
        out.marker_errors_m[f] = errors
        out.flags[f] = int(flags)
        out.iterations[f] = iters
        out.restarts[f] = self.restarts

    def _take_warm(self, warm: WarmFrames, out: ChunkResult, filled_any, sqrt_w) -> None:
        """Flags and tracker state after frames solved in C (their poses and errors are in
        `out` already), as solve_frame sets them."""
        if warm.done == 0:
            return
        rows = slice(warm.first, warm.first + warm.done)
        flags = np.where(filled_any[rows], int(FrameFlag.FILLED_MARKERS), 0)
        flags |= self._quality_flags(warm.converged, out.marker_errors_m[rows], sqrt_w[rows] > 0)
        out.flags[rows] = flags
        out.iterations[rows] = warm.iterations
        last = warm.first + warm.done - 1
        poses = [self._pose_at(out, k) for k in (last - 1, last) if k >= warm.first]
        self.before_previous = poses[0] if len(poses) == 2 else self.previous
        self.previous = poses[-1]

    def _quality_flags(self, converged, errors, present) -> np.ndarray:
        """(F,) NOT_CONVERGED, HIGH_ERROR and UNDERDETERMINED bits of solved frames:
        converged (F,), marker errors (F, M) m (NaN: missing), present (F, M)."""
        flags = np.where(converged, 0, int(FrameFlag.NOT_CONVERGED))
        high = np.fmax.reduce(errors, axis=1) > self.problem.settings.high_error_m  # nanmax
        flags |= np.where(high, int(FrameFlag.HIGH_ERROR), 0)
        missing = self._segments.missing_rows(present)
        return flags | np.where(missing, int(FrameFlag.UNDERDETERMINED), 0)

    @staticmethod
    def _pose_at(out: ChunkResult, f: int) -> FramePose:
        return FramePose(
            out.p_lab_root_m[f].copy(), out.R_lab_root[f].copy(), out.coordinates[f].copy()
        )
