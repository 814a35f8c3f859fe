"""Warm-started frames solved in C, many per call (ik_track.c's ik_track_warm).

A warm frame that needs no re-solve costs one LM solve in C; its Python bookkeeping (loading
the frame, the marker errors, the local-minimum tests, the flags) cost as much again. The C
loop does that bookkeeping rule for rule as TrialTracker does and hands a frame back to
Python when it needs more than a warm solve (a re-solve, a cold start); a frame's result does
not depend on which of the two solved it, up to the summation order of its RMS.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.ik.core import IKProblem
from roofing_pipeline.ik.solver import FramePose, FrameSolver

_MAX_HISTORY = 64  # the C loop's window buffer


class RmsHistory:
    """The last `size` frame RMS values (m) and the frames since the last outlier retry:
    TrialTracker's state from frame to frame, in arrays the C loop updates in place."""

    def __init__(self, size: int) -> None:
        if not 1 <= size <= _MAX_HISTORY:
            raise ValueError(f"RMS history of {size} frames: 1 to {_MAX_HISTORY}")
        self.values = np.zeros(size)
        self.counters = np.zeros(3, dtype=np.int64)  # count, next slot, frames since retry

    def __len__(self) -> int:
        return int(self.counters[0])

    def append(self, rms: float) -> None:
        count, head, _ = self.counters
        self.values[head] = rms  # a ring: the oldest value is replaced once full
        self.counters[1] = (head + 1) % len(self.values)
        self.counters[0] = min(count + 1, len(self.values))

    def median(self) -> float:
        """np.median of the values (NaN if one is NaN)."""
        return float(np.median(self.values[: len(self)]))

    @property
    def frames_since_retry(self) -> int:
        return int(self.counters[2])

    @frames_since_retry.setter
    def frames_since_retry(self, value: int) -> None:
        self.counters[2] = value


@dataclass(frozen=True)
class WarmFrames:
    """Frames [first, first + done) of a chunk solved warm in C; their rows are written in
    the chunk's output arrays. iterations, converged: (done,)."""

    first: int
    done: int
    iterations: np.ndarray
    converged: np.ndarray


class NativeTracking:
    """The C loop bound to one warm solver; None from `bind` when the solver has no C loop."""

    def __init__(self, problem: IKProblem, solver: FrameSolver) -> None:
        s = problem.settings
        self.problem, self.solver, self._lm = problem, solver, solver._native
        self._reals = np.array(
            [s.jump_deg, s.error_jump_factor, s.high_error_m, s.restart_error_factor]
        )
        self._root = np.ascontiguousarray(problem.root_marker_mask, dtype=np.uint8)
        self._rotational = np.ascontiguousarray(problem.rotational, dtype=np.uint8)
        self._start = np.zeros(12 + problem.n_coordinates)
        self._work = np.zeros(2 * problem.n_markers)

    @classmethod
    def bind(cls, problem: IKProblem, solver: FrameSolver) -> NativeTracking | None:
        # A negative high-error line counts missing markers as outliers: Python's rule only.
        if solver._native is None or problem.settings.high_error_m < 0:
            return None
        return cls(problem, solver)

    def solve(self, first: int, arrays: dict, previous: FramePose, history: RmsHistory):
        """Warm frames from `first` on, while their weights equal frame `first`'s.

        arrays: the chunk's inputs targets_m (F, M, 3), sqrt_w (F, M) and its outputs
        p_lab_root_m (F, 3), R_lab_root (F, 3, 3), coordinates (F, n), marker_errors_m (F, M),
        model_markers_lab_m (F, M, 3), all C-contiguous float64.
        """
        s, F = self.problem.settings, len(arrays["sqrt_w"])
        ref_w = np.ascontiguousarray(arrays["sqrt_w"][first])
        self.solver.prepare_native(ref_w)
        self._start[:3] = previous.p_lab_root_m
        self._start[3:12] = previous.R_lab_root.T.reshape(-1)  # column-major
        self._start[12:] = previous.coordinates
        n_left = F - first
        iterations, converged = np.zeros(n_left, np.int64), np.zeros(n_left, np.int64)
        ints = np.array(
            [n_left, self.problem.n_markers, self.problem.n_coordinates,
             s.min_root_markers, s.retry_every, len(history.values)], dtype=np.int64,
        )  # fmt: skip
        rows = [arrays[k][first:] for k in ("targets_m", "sqrt_w")]
        outs = [arrays[k][first:] for k in ("p_lab_root_m", "R_lab_root", "coordinates")]
        pointers = [
            ints, self._reals, *rows, ref_w, self._root, self._rotational, self._start,
            history.values, history.counters, *outs, arrays["marker_errors_m"][first:],
            iterations, converged, self._work, arrays["model_markers_lab_m"][first:],
        ]  # fmt: skip
        context = _Context(pointers)
        done = self._lm.track(context, s.max_iterations)
        return WarmFrames(first, done, iterations[:done], converged[:done].astype(bool))


class _Context:
    """A C array of the arrays' data pointers (the arrays are kept alive with it)."""

    def __init__(self, arrays: list[np.ndarray]) -> None:
        for a in arrays:
            if not a.flags.c_contiguous:
                raise ValueError("the C loop needs C-contiguous arrays")
        self._arrays = arrays
        self.context = (ctypes.c_void_p * len(arrays))(*[a.ctypes.data for a in arrays])
