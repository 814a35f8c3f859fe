"""Solve one frame: projected Levenberg-Marquardt on the compiled weighted residual."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.errors import SolverError
from roofing_pipeline.ik.compiled import CompiledFunction, NativeLM
from roofing_pipeline.ik.core import IKProblem
from roofing_pipeline.rotations import exp_so3


@dataclass(frozen=True)
class FramePose:
    """A model configuration: root pose in the lab and the free coordinates.

    p_lab_root_m: (3,) root position (m). R_lab_root: (3, 3) root orientation.
    coordinates: (n,) free coordinates in model order (rad, or m for translations).
    """

    p_lab_root_m: np.ndarray
    R_lab_root: np.ndarray
    coordinates: np.ndarray


@dataclass(frozen=True)
class FrameSolution:
    """The solved pose of one frame and how the solve went.

    model_points_m: (M, 3) model marker positions at the solution (m).
    cost: sum of w_i ||error_i||^2 plus the (tiny) regularisation, in w * m^2.
    """

    pose: FramePose
    model_points_m: np.ndarray
    cost: float
    iterations: int
    converged: bool


class FrameSolver:
    """Reusable per-frame solver bound to one problem (holds work buffers, not thread-safe)."""

    def __init__(self, problem: IKProblem) -> None:
        self.problem = problem
        self._n_x = 6 + problem.n_coordinates
        self._pulls = problem.pulls(0.0)
        self._pulls_weight = 0.0
        # The LM loop in C when the residual is compiled (NumPy per iteration cost 5x the
        # residual); the loop below otherwise, which it mirrors rule for rule.
        residual, s = problem.residual, problem.settings
        self._native = None
        if isinstance(residual, CompiledFunction):
            tolerances = (s.step_tolerance, s.cost_tolerance)
            try:
                self._native = NativeLM(residual, problem.lower, problem.upper, tolerances)
            except SolverError as exc:  # a cached residual, but no compiler for the loop
                warnings.warn(f"IK loop runs in NumPy ({exc}); expect ~5x slower", stacklevel=2)

    def _set_pulls(self, sqrt_w: np.ndarray) -> None:
        # The coordinate-task pulls follow the frame's total marker weight, which changes only
        # when markers come and go: recompute them only then.
        weight = float(np.dot(sqrt_w, sqrt_w))
        if weight != self._pulls_weight:
            self._pulls, self._pulls_weight = self.problem.pulls(weight), weight
            for value in self._pulls:  # read-only: the compiled function copies them once
                value.setflags(write=False)

    def evaluate(self, pose: FramePose, targets, sqrt_w):
        """Residual, Jacobian, cost and model points; targets/sqrt_w None = as last call
        (the coordinate-task pulls follow the frame's total marker weight)."""
        prob = self.problem
        if sqrt_w is not None:
            self._set_pulls(sqrt_w)
        r, J, points = prob.residual(
            pose.p_lab_root_m,
            pose.R_lab_root,
            pose.coordinates,
            targets,
            sqrt_w,
            prob.offsets_in_joint_m,
            prob.translations_m,
            prob.drive_scales,
            *self._pulls,
        )
        r = r.ravel().copy()
        return r, J.copy(), float(r @ r), points.T.copy()

    def _step(self, pose: FramePose, dx: np.ndarray) -> FramePose:
        prob = self.problem
        coordinates = np.clip(pose.coordinates + dx[6:], prob.lower, prob.upper)
        return FramePose(
            p_lab_root_m=pose.p_lab_root_m + dx[:3],
            R_lab_root=pose.R_lab_root @ exp_so3(dx[3:6]),
            coordinates=coordinates,
        )

    def _free_mask(self, pose: FramePose, g: np.ndarray) -> np.ndarray:
        # A coordinate on a bound whose gradient points outwards stays fixed this iteration.
        prob = self.problem
        a = pose.coordinates
        at_lower = (a <= prob.lower + 1e-12) & (g[6:] > 0)
        at_upper = (a >= prob.upper - 1e-12) & (g[6:] < 0)
        free = np.ones(self._n_x, dtype=bool)
        free[6:] = ~(at_lower | at_upper)
        return free

    def _negligible(self, pose: FramePose, dx, step, g_free, h_free, lam, cost, share=1.0):
        """A step not worth evaluating: below the step tolerance, or its Gauss-Newton model
        decrease -(2 g.dx + dx^T H dx), from the damped system, below `share` of the
        relative cost tolerance (near a minimum it tracks the true decrease closely); a step
        that a bound would clamp is always evaluated. As ik_lm.c's loop."""
        prob = self.problem
        moved = pose.coordinates + dx[6:]
        if np.any((moved < prob.lower) | (moved > prob.upper)):
            return False
        predicted = float(np.sum(step * (-g_free + (lam * h_free + 1e-12) * step)))
        s = prob.settings
        return bool(np.max(np.abs(step), initial=0.0) < s.step_tolerance) or (
            predicted <= share * s.cost_tolerance * cost
        )

    def solve(
        self,
        targets_m: np.ndarray,
        sqrt_weights: np.ndarray,
        start: FramePose,
        *,
        max_iterations: int,
    ) -> FrameSolution:
        """Minimise sum w_i ||m_i(q) - targets_i||^2 from `start`.

        targets_m: (M, 3) measured positions (m), any value where sqrt_weights is 0.
        sqrt_weights: (M,) square roots of the frame's marker weights (0 drops a marker).
        """
        if self._native is not None:
            return self._solve_native(targets_m, sqrt_weights, start, max_iterations)
        # the NumPy loop only (no compiler)
        from scipy.linalg.lapack import dposv as _dposv
        from scipy.linalg.lapack import dpotrs as _dpotrs

        targets = np.where(np.isfinite(targets_m), targets_m, 0.0).T
        tol = self.problem.settings.step_tolerance
        rel_tol = self.problem.settings.cost_tolerance
        pose = start
        r, J, cost, points = self.evaluate(pose, targets, sqrt_weights)
        lam = 1e-6
        converged = near = False  # near: the last step accepted took < 1% off the cost
        factor = None  # the last factorisation: (U, free mask, lam, diagonal of H)
        iteration = 0
        while iteration < max_iterations:
            iteration += 1
            g = J.T @ r
            if near and factor is not None:  # ik_lm.c's test before forming the system
                U, free_f, lam_f, h_f = factor
                if np.array_equal(self._free_mask(pose, g), free_f):
                    step, _ = _dpotrs(U, -g[free_f])
                    dx = np.zeros(self._n_x)
                    dx[free_f] = step
                    if self._negligible(pose, dx, step, g[free_f], h_f, lam_f, cost, share=0.5):
                        converged = True
                        break
            near = False
            H = J.T @ J
            free = self._free_mask(pose, g)
            all_free = free.all()
            Hf = H if all_free else H[np.ix_(free, free)]
            A = Hf.copy()
            A.flat[:: A.shape[0] + 1] *= 1.0 + lam
            A.flat[:: A.shape[0] + 1] += 1e-12
            U, step, info = _dposv(A, -(g if all_free else g[free]))
            if info != 0:
                factor = None
                lam = max(lam * 10.0, 1e-6)
                continue
            h = np.diag(Hf).copy()
            factor = (U, free, lam, h)
            dx = np.zeros(self._n_x)
            dx[free] = step
            if self._negligible(pose, dx, step, g[free], h, lam, cost):
                converged = True
                break
            candidate = self._step(pose, dx)
            r_new, J_new, cost_new, points_new = self.evaluate(candidate, None, None)
            if cost_new <= cost:
                small = np.max(np.abs(dx)) < tol or cost - cost_new <= rel_tol * cost
                near = cost - cost_new <= 1e-2 * cost
                pose, r, J, cost, points = candidate, r_new, J_new, cost_new, points_new
                lam = max(lam * 0.2, 1e-9)
                if small:
                    converged = True
                    break
            else:
                lam = max(lam * 10.0, 1e-4)
                if lam > 1e10:
                    converged = True  # no descent direction left: a (local) minimum
                    break
        return FrameSolution(
            pose=pose, model_points_m=points, cost=cost, iterations=iteration, converged=converged
        )

    def prepare_native(self, sqrt_weights: np.ndarray) -> None:
        """Load the constant inputs and the pulls of frames weighing `sqrt_weights` (M,)
        into the compiled residual, for the C tracking loop (track_native)."""
        prob = self.problem
        self._set_pulls(sqrt_weights)
        prob.residual.load(
            None, None, None, None, None, prob.offsets_in_joint_m, prob.translations_m,
            prob.drive_scales, *self._pulls,
        )  # fmt: skip

    def _solve_native(self, targets_m, sqrt_weights, start: FramePose, max_iterations: int):
        prob, lm, f = self.problem, self._native, self.problem.residual
        self._set_pulls(sqrt_weights)
        p, R, x = lm.pose[0]
        p[:] = start.p_lab_root_m
        R[:] = start.R_lab_root.T.reshape(-1)  # column-major
        x[:] = start.coordinates
        # (M, 3) row-major is the (3, M) column-major layout CasADi expects
        targets = f.input_buffer(3)
        targets[:] = targets_m.reshape(-1)
        targets[~np.isfinite(targets)] = 0.0
        f.input_buffer(4)[:] = sqrt_weights
        f.load(
            None, None, None, None, None, prob.offsets_in_joint_m, prob.translations_m,
            prob.drive_scales, *self._pulls,
        )  # fmt: skip
        slot = lm.run(max_iterations)
        p, R, x = lm.pose[slot]
        cost, iterations, converged = lm.result.tolist()
        pose = FramePose(p.copy(), R.reshape(3, 3).T.copy(), x.copy())
        points = lm.outputs[slot][2].T.copy()
        return FrameSolution(pose, points, cost, int(iterations), bool(converged))
