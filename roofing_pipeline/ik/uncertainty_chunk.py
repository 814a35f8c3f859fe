"""A solved chunk's (or batch's) uncertainty at its anchor frames, where its outputs are made.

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

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roofing_pipeline.ik.core import IKProblem
from roofing_pipeline.ik.uncertainty import AnchorCovariances, AnchorInputs, NoiseSums, covariances
from roofing_pipeline.ik.uncertainty_jacobians import OutputJacobians
from roofing_pipeline.ik.uncertainty_native import (
    native_anchors,
    native_covariances,
    native_pattern,
)

# Anchors computed together: the batch's arrays stay within a few MB (NumPy's dense ones;
# the kernel's: its inputs and outputs, ~30 kB an anchor).
BATCH = 32
NATIVE_BATCH = 256
# A coordinate this close to a bound is held by it (the solver clips onto bounds).
BOUND_TOLERANCE = 1e-10
# Every NOISE_EVERY-th anchor, and every anchor with filled samples, lends its residuals to
# the noise estimate (a trial-wide average: a sample of frames tells it; the bench trial's
# measured noise level with every anchor and with 1 in 8 differ by 0.4 %); 1 in fewer where
# the trial would have fewer than NOISE_ANCHORS, each chunk its share by frames (1200 frames
# of 2 mm noise, low-passed, have 60 anchors: 8 of them put the level 11 % above what all
# of them give, and 8 others 8 % below).
NOISE_EVERY = 8
NOISE_ANCHORS = 32


@dataclass(frozen=True)
class ChunkUncertainty:
    """A chunk's AnchorCovariances and its NoiseSums (ik.uncertainty); seconds: the time
    they took (s, wall clock of the process that made them)."""

    anchors: AnchorCovariances
    noise: NoiseSums
    seconds: float = 0.0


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
    solved, changed = runs(coordinates, R_lab_root, sqrt_w, filled, held)
    F = len(solved)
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


def settled(held: np.ndarray, *, frames: int) -> np.ndarray:
    """(F, n) `held` (a coordinate on its bound) without its short spells: a run of frames on,
    or off, a bound shorter than `frames` takes the state of the run before it (the first
    run: of the first long one). A coordinate that flickers onto its bound and off again
    (the solver clips it there every few frames, as pro_sup does on the bench trial, 476
    times in 6000 frames) would otherwise make two anchors per flicker, for covariances
    that differ by whether one coordinate is held; frames=1 keeps every change."""
    out = held.copy()
    if frames <= 1:
        return out
    for j in np.flatnonzero(held.any(axis=0) & ~held.all(axis=0)):
        h = held[:, j]
        starts = np.flatnonzero(np.concatenate([[True], h[1:] != h[:-1]]))
        lengths = np.diff(np.concatenate([starts, [len(h)]]))
        long = lengths >= frames
        if not long.any():
            continue
        source = np.where(long, np.arange(len(starts)), -1)
        source = np.maximum.accumulate(source)  # the last long run at or before each run
        first = int(np.argmax(long))
        source[source < 0] = first
        out[:, j] = np.repeat(h[starts][source], lengths)
    return out


@dataclass(frozen=True)
class UncertaintyMaker:
    """A chunk's ChunkUncertainty (picklable; `then`'s part in ik.pose_maker).

    problem: the IK problem (its weights, pulls, bounds); residual: a compiled residual of
    its own (not the solver's buffers); jacobians: the model's OutputJacobians;
    prior_sd: prior_sd(problem); stride, anchor_rad, settle: the anchors' rule (settle:
    settled's frames); shape: the C kernel's uncertainty_native.KernelShape (None: the
    NumPy path, ik.uncertainty); trial_frames: the trial's frames, which share the noise
    sample's minimum among its chunks (0: each chunk is a trial).
    """

    problem: IKProblem
    residual: object
    jacobians: OutputJacobians
    prior_sd: np.ndarray
    stride: int
    anchor_rad: float
    settle: int
    shape: object = None
    trial_frames: int = 0

    def __call__(
        self, result, sqrt_w: np.ndarray, filled: np.ndarray, *, start: int
    ) -> ChunkUncertainty:
        """result: the chunk's ChunkResult; sqrt_w, filled: (F, M) its solver inputs; start:
        its first frame in the trial (the anchors' frames are the trial's)."""
        t0 = time.perf_counter()
        held = self._held(result.coordinates)
        lib = self.library()
        if lib is None:
            held = settled(held, frames=self.settle)
            frames = choose_anchors(
                result.coordinates, result.R_lab_root, sqrt_w, filled, held,
                stride=self.stride, anchor_rad=self.anchor_rad,
            )  # fmt: skip
        else:
            solved = _solved(result.coordinates, result.R_lab_root)
            held, flags = native_pattern(lib, sqrt_w, filled, held, solved, settle=self.settle)
            frames = native_anchors(lib, result.coordinates, result.R_lab_root, flags,
                                    stride=self.stride, anchor_rad=self.anchor_rad)  # fmt: skip
        parts, noise = [], NoiseSums.zero()
        batch_size = BATCH if lib is None else NATIVE_BATCH
        step = self._noise_step(len(frames), len(sqrt_w))
        for first in range(0, len(frames), batch_size):
            batch = frames[first : first + batch_size]
            every = (first + np.arange(len(batch))) % step == 0
            flags = every | (filled[batch] & (sqrt_w[batch] > 0)).any(axis=1)
            (kp, rot, coords), sums = self._batch(lib, result, sqrt_w, filled, held, batch, flags)
            parts.append((kp, rot, coords))
            noise = noise + sums
        if parts:
            kp, rot, coords = (p[0] if len(p) == 1 else np.concatenate(p)
                               for p in zip(*parts, strict=True))  # fmt: skip
        else:
            kp = rot = np.zeros((0, 3, self.jacobians.n_keypoints, 3, 3))
            coords = np.zeros((0, 3, self.jacobians.n_coordinates))
        anchors = AnchorCovariances(start + frames, kp, rot, coords)
        return ChunkUncertainty(anchors, noise, time.perf_counter() - t0)

    def _noise_step(self, anchors: int, frames: int) -> int:
        """1 in how many of a chunk's `anchors` (over `frames`) lend their residuals."""
        share = frames / self.trial_frames if self.trial_frames > frames else 1.0
        wanted = max(1, math.ceil(NOISE_ANCHORS * share))
        return max(1, min(NOISE_EVERY, anchors // wanted))

    def library(self):
        """The C kernel's library (None: the NumPy path)."""
        if self.shape is None:
            return None
        from roofing_pipeline.ik.uncertainty_native import kernel_library

        return kernel_library(Path(self.residual._library).parent)

    def _held(self, x: np.ndarray) -> np.ndarray:
        """(F, n) coordinates on a bound (held there)."""
        prob = self.problem
        return (x <= prob.lower + BOUND_TOLERANCE) | (x >= prob.upper - BOUND_TOLERANCE)

    def _pulls(self, sqrt_w: np.ndarray):
        """IKProblem.pulls of A frames at once: (sqrt_reg, reg_target, root_sqrt_w) (A, ...)
        and the prior's variance per pull row (A, R - 3M), cost units."""
        total = np.sum(sqrt_w**2, axis=1)[:, None]
        sqrt_reg, target, root, _ = self.problem.pulls(total)
        sqrt_pull = np.concatenate([sqrt_reg, root], axis=1)
        return sqrt_reg, target, root, sqrt_pull**2 * self.prior_sd**2

    def _batch(self, lib, result, sqrt_w, filled, held, frames, noise):
        prob = self.problem
        p, R, x = result.p_lab_root_m[frames], result.R_lab_root[frames], result.coordinates[frames]
        w = sqrt_w[frames]
        sqrt_reg, target, root, prior_var = self._pulls(w)
        free = np.concatenate([np.ones((len(frames), 6), bool), ~held[frames]], axis=1)
        fill = filled[frames] & (w > 0)
        errors = result.marker_errors_m[frames]
        if lib is None:
            J = self._dense_jacobians(p, R, x, w, sqrt_reg, target, root)
            inputs = AnchorInputs(
                J=J, sqrt_w=w, filled=fill, prior_var=prior_var, free=free, errors_m=errors,
                outputs=self.jacobians.evaluate(p, R, x),
            )  # fmt: skip
            return covariances(inputs, noise=noise)
        res = self.residual
        res.load(None, None, None, np.zeros((3, prob.n_markers)), None, prob.offsets_in_joint_m,
                 prob.translations_m, prob.drive_scales, None, None, None,
                 prob.root_task_targets)  # fmt: skip
        R_cm = np.swapaxes(R, 1, 2).reshape(len(frames), 9)
        _, Jv, _ = res.rows(p, R_cm, x, None, w, None, None, None, sqrt_reg, target, root, None,
                            raw=True)  # fmt: skip
        values = (Jv, *self.jacobians.nonzeros(p, R, x))
        return native_covariances(
            lib, self.shape, values, sqrt_w=w, filled=fill, prior_var=prior_var, free=free,
            errors_m=errors, noise=noise,
        )  # fmt: skip

    def _dense_jacobians(self, p, R, x, sqrt_w, sqrt_reg, target, root) -> np.ndarray:
        """(A, R, nx) the residual's dense Jacobian at A frames (the NumPy path)."""
        prob = self.problem
        targets = np.zeros((3, prob.n_markers))
        Js = []
        for k in range(len(p)):
            _, J, _ = self.residual(
                p[k], R[k], x[k], targets, sqrt_w[k], prob.offsets_in_joint_m,
                prob.translations_m, prob.drive_scales, sqrt_reg[k], target[k], root[k],
                prob.root_task_targets,
            )  # fmt: skip
            Js.append(np.array(J))
        return np.array(Js)


def runs(coordinates, R_lab_root, sqrt_w, filled, held):
    """(solved (F,), changed (F,)): the frames solved, and those whose markers (weights,
    fills), bound states or solved state differ from the frame before (the first: True);
    choose_anchors' runs (uncertainty_kernel.c's unc_pattern: the same in C)."""
    solved = _solved(coordinates, R_lab_root)
    pattern = np.concatenate([sqrt_w, filled, held], axis=1)
    changed = np.ones(len(solved), bool)
    changed[1:] = np.any(pattern[1:] != pattern[:-1], axis=1) | (solved[1:] != solved[:-1])
    return solved, changed


def _solved(coordinates: np.ndarray, R_lab_root: np.ndarray) -> np.ndarray:
    """(F,) the frames solved (their coordinates, or without any, their rotation, finite)."""
    if coordinates.shape[1]:
        return np.isfinite(coordinates[:, 0])
    return np.isfinite(R_lab_root[:, 0, 0])


def separate_residual(residual):
    """A compiled residual with buffers of its own (the solver's stay untouched)."""
    from roofing_pipeline.ik.compiled import CompiledFunction

    if not isinstance(residual, CompiledFunction):
        return residual
    copy = CompiledFunction.__new__(CompiledFunction)
    copy.__setstate__(residual.__getstate__())
    return copy
