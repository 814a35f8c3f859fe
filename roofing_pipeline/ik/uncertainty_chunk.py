"""A solved chunk's uncertainty at its anchor frames, in the process that solved it.

The covariance changes with the pose (lever arms) and with which markers a frame has. It is
computed at anchor frames and interpolated linearly between them (ik.uncertainty_trial):
every frame whose markers (present, filled, weights) differ from the frame before, and the
frame before it; the first and last frame of each run of solved frames; and between them the
last frame before any coordinate or the root's orientation has turned by more than
`uncertainty_anchor_deg` since the last anchor, or `uncertainty_stride` frames have passed.
Covariances that turn by theta between two anchors are off by O(theta^2) in between
(measured: scripts/calibrate_uncertainty.py). NumPy and compiled code only (a worker's).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roofing_pipeline.ik.core import IKProblem
from roofing_pipeline.ik.uncertainty import AnchorCovariances, AnchorInputs, NoiseSums, covariances
from roofing_pipeline.ik.uncertainty_jacobians import OutputJacobians

# Anchors computed together: the batch's arrays stay within a few MB.
BATCH = 32
# A coordinate this close to a bound is held by it (the solver clips onto bounds).
BOUND_TOLERANCE = 1e-10
# Every NOISE_EVERY-th anchor, and every anchor with filled samples, lends its residuals to
# the noise estimate (a trial-wide average: a sample of frames tells it; 4 measured).
NOISE_EVERY = 4


@dataclass(frozen=True)
class ChunkUncertainty:
    """A chunk's AnchorCovariances and its NoiseSums (ik.uncertainty)."""

    anchors: AnchorCovariances
    noise: NoiseSums


def prior_sd(problem: IKProblem, coupled: np.ndarray) -> np.ndarray:
    """(n + n_coupled + 6,) the prior spread of what each pull row holds, in its coordinate's
    units: a uniform prior over the coordinate's range, sd = range / sqrt(12), a range wider
    than a turn (or unbounded) taken as a turn (2 pi rad) and a translation's as 1 m; a
    coupled pair's difference, both spreads together. The root's coordinate tasks (rare):
    a turn, a metre. coupled: (n_coupled, 2) the pairs' free-coordinate indices."""
    span = problem.sample_upper - problem.sample_lower
    cap = np.where(problem.rotational, 2 * np.pi, 1.0)
    span = np.where(np.isfinite(span) & (span > 0), np.minimum(span, cap), cap)
    sd = span / np.sqrt(12.0)
    pairs = np.hypot(sd[coupled[:, 0]], sd[coupled[:, 1]]) if len(coupled) else np.zeros(0)
    root = np.array([1.0, 1.0, 1.0, 2 * np.pi, 2 * np.pi, 2 * np.pi]) / np.sqrt(12.0)
    return np.concatenate([sd, pairs, root])


def choose_anchors(
    coordinates: np.ndarray,
    R_lab_root: np.ndarray,
    sqrt_w: np.ndarray,
    filled: np.ndarray,
    held: np.ndarray,
    *,
    stride: int,
    anchor_rad: float,
) -> np.ndarray:
    """(A,) the anchor frames of a chunk (module docstring); coordinates (F, n) NaN where not
    solved, R_lab_root (F, 3, 3), sqrt_w and filled (F, M), held (F, n) on a bound."""
    solved = np.isfinite(coordinates[:, 0]) if coordinates.shape[1] else np.isfinite(
        R_lab_root[:, 0, 0]
    )  # fmt: skip
    F = len(solved)
    pattern = np.concatenate([sqrt_w, filled, held], axis=1)
    changed = np.ones(F, bool)
    changed[1:] = np.any(pattern[1:] != pattern[:-1], axis=1) | (solved[1:] != solved[:-1])
    anchors: list[int] = []
    last = -1

    def turned(f: int, a: int) -> float:
        angle = np.max(np.abs(coordinates[f] - coordinates[a]), initial=0.0)
        cos = (np.trace(R_lab_root[a].T @ R_lab_root[f]) - 1.0) / 2.0
        return max(float(angle), float(np.arccos(np.clip(cos, -1.0, 1.0))))

    for f in range(F):
        if not solved[f]:
            last = -1
            continue
        ends_run = f + 1 == F or not solved[f + 1] or changed[f + 1]
        if last < 0 or changed[f] or ends_run:
            anchors.append(f)
            last = f
        elif f - last >= stride or turned(f, last) > anchor_rad:
            # the last frame within the rule, then f itself if it jumped from there
            last = f - 1 if f - 1 > last else f
            anchors.append(last)
            if last != f and turned(f, last) > anchor_rad:
                anchors.append(f)
                last = f
    return np.array(sorted(set(anchors)), dtype=int)


@dataclass(frozen=True)
class UncertaintyMaker:
    """A chunk's ChunkUncertainty (picklable; `then`'s part in ik.pose_maker).

    problem: the IK problem (its weights, pulls, bounds); residual: a compiled residual of
    its own (not the solver's buffers); jacobians: the model's OutputJacobians;
    prior_sd: prior_sd(problem); stride, anchor_rad: the anchors' rule.
    """

    problem: IKProblem
    residual: object
    jacobians: OutputJacobians
    prior_sd: np.ndarray
    stride: int
    anchor_rad: float

    def __call__(
        self, result, sqrt_w: np.ndarray, filled: np.ndarray, *, start: int
    ) -> ChunkUncertainty:
        """result: the chunk's ChunkResult; sqrt_w, filled: (F, M) its solver inputs; start:
        its first frame in the trial (the anchors' frames are the trial's)."""
        frames = choose_anchors(
            result.coordinates, result.R_lab_root, sqrt_w, filled, self._held(result.coordinates),
            stride=self.stride, anchor_rad=self.anchor_rad,
        )  # fmt: skip
        parts, noise = [], NoiseSums.zero()
        for first in range(0, len(frames), BATCH):
            batch = frames[first : first + BATCH]
            inputs = self._inputs(result, sqrt_w, filled, batch)
            every = (first + np.arange(len(batch))) % NOISE_EVERY == 0
            (kp, rot, coords), sums = covariances(inputs, noise=every | inputs.filled.any(axis=1))
            parts.append((kp, rot, coords))
            noise = noise + sums
        if parts:
            kp, rot, coords = (np.concatenate(p) for p in zip(*parts, strict=True))
        else:
            kp = rot = np.zeros((0, 3, self.jacobians.n_keypoints, 3, 3))
            coords = np.zeros((0, 3, self.jacobians.n_coordinates))
        return ChunkUncertainty(AnchorCovariances(start + frames, kp, rot, coords), noise)

    def _held(self, x: np.ndarray) -> np.ndarray:
        """(F, n) coordinates on a bound (held there)."""
        prob = self.problem
        return (x <= prob.lower + BOUND_TOLERANCE) | (x >= prob.upper - BOUND_TOLERANCE)

    def _inputs(self, result, sqrt_w, filled, frames) -> AnchorInputs:
        prob = self.problem
        p, R, x = result.p_lab_root_m[frames], result.R_lab_root[frames], result.coordinates[frames]
        Js, prior = [], []
        targets = np.zeros((3, prob.n_markers))
        for f, pf, Rf, xf in zip(frames, p, R, x, strict=True):
            w = sqrt_w[f]
            pulls = prob.pulls(float(np.dot(w, w)))
            _, J, _ = self.residual(
                pf, Rf, xf, targets, w, prob.offsets_in_joint_m, prob.translations_m,
                prob.drive_scales, *pulls,
            )  # fmt: skip
            Js.append(np.array(J))
            sqrt_pull = np.concatenate([pulls[0], pulls[2]])
            prior.append(sqrt_pull**2 * self.prior_sd**2)
        free = np.concatenate([np.ones((len(frames), 6), bool), ~self._held(x)], axis=1)
        return AnchorInputs(
            J=np.array(Js),
            sqrt_w=sqrt_w[frames],
            filled=filled[frames] & (sqrt_w[frames] > 0),
            prior_var=np.array(prior),
            free=free,
            errors_m=result.marker_errors_m[frames],
            outputs=self.jacobians.evaluate(p, R, x),
        )


def separate_residual(residual):
    """A compiled residual with buffers of its own (the solver's stay untouched)."""
    from roofing_pipeline.ik.compiled import CompiledFunction

    if not isinstance(residual, CompiledFunction):
        return residual
    copy = CompiledFunction.__new__(CompiledFunction)
    copy.__setstate__(residual.__getstate__())
    return copy
