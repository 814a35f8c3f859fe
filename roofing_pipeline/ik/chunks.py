"""A trial's marker arrays cut into chunks, and the solve of one chunk in any process."""

from __future__ import annotations

import functools
import sys
from dataclasses import dataclass

import numpy as np
from threadpoolctl import ThreadpoolController

from roofing_pipeline.ik.core import IKProblem
from roofing_pipeline.ik.track import ChunkResult, TrialTracker
from roofing_pipeline.worker_warnings import recording_warnings

# Trials of at least this many chunks have their last two split in halves.
SPLIT_FROM_CHUNKS = 4


@functools.lru_cache(maxsize=16)
def chunk_bounds(n_frames: int, chunk_frames: int) -> tuple[int, ...]:
    """First frames of a trial's chunks, then n_frames: chunks of chunk_frames frames (the
    last may be shorter), except that a trial of at least SPLIT_FROM_CHUNKS chunks has its
    last two cut in halves. The layout depends on the trial alone, never on the workers.

    Why the halves: a process that has finished waits for the chunks the others are on,
    half a chunk on average; on 2 processes the bench trial's ends waited 3-20 ms (of
    0.25 s) for its 17 ms chunks. Two more cold starts cost 1-2 ms.
    """
    bounds = [*range(0, n_frames, chunk_frames), n_frames]
    if len(bounds) - 1 >= SPLIT_FROM_CHUNKS:
        a, b, c = bounds[-3:]
        bounds[-3:] = sorted({a, (a + b) // 2, b, (b + c) // 2, c})  # a 1-frame chunk stays
    return tuple(bounds)


@dataclass(frozen=True)
class ChunkInput:
    """What a process needs for one chunk: frames [start, stop) of the trial's marker arrays
    and their times (s)."""

    start: int
    targets_m: np.ndarray
    sqrt_w: np.ndarray
    filled: np.ndarray
    time_s: np.ndarray


@dataclass(frozen=True)
class TrialInputs:
    """A whole trial's solver inputs in the problem's marker order, cut into chunks.

    targets_m: (F, M, 3) lab (m), NaN where missing; sqrt_w: (F, M) sqrt of the frame's
    marker weights; filled: (F, M) gap-filled; time_s: (F,) s; chunk_frames: frames per
    chunk (chunk_bounds: the last ones may be shorter).
    """

    targets_m: np.ndarray
    sqrt_w: np.ndarray
    filled: np.ndarray
    time_s: np.ndarray
    chunk_frames: int

    @property
    def n_frames(self) -> int:
        return len(self.time_s)

    @property
    def bounds(self) -> tuple[int, ...]:
        """First frames of the chunks, then n_frames (chunk_bounds)."""
        return chunk_bounds(self.n_frames, self.chunk_frames)

    @property
    def n_chunks(self) -> int:
        return len(self.bounds) - 1

    def frames(self, start: int, count: int) -> ChunkInput:
        """Frames start .. start + count - 1 as a ChunkInput of views (not copies: for
        outputs made in this process from its own inputs)."""
        rows = slice(start, start + count)
        return ChunkInput(
            start, self.targets_m[rows], self.sqrt_w[rows], self.filled[rows], self.time_s[rows]
        )

    def chunk(self, k: int) -> ChunkInput:
        """Chunk k (0-based), its arrays copied (inputs may be read-only file maps)."""
        bounds = self.bounds
        rows = slice(bounds[k], bounds[k + 1])
        return ChunkInput(
            bounds[k],
            np.array(self.targets_m[rows]),
            np.array(self.sqrt_w[rows]),
            np.array(self.filled[rows]),
            np.array(self.time_s[rows]),
        )


# The last problem's tracker: made once per process (its solvers and their buffers take
# milliseconds), reset for every chunk, since every chunk starts cold.
_TRACKER: list = [None, None]


def prepare_tracker(problem: IKProblem) -> TrialTracker:
    """This process's tracker of problem, made if it is new (3-6 ms)."""
    if _TRACKER[0] is not problem:
        _TRACKER[:] = [problem, TrialTracker(problem)]
    return _TRACKER[1]


def solve_chunk(problem: IKProblem, chunk: ChunkInput) -> ChunkResult:
    """One chunk's frames, from a cold start: who solves it does not change its result."""
    tracker = prepare_tracker(problem)
    tracker.reset()
    return tracker.solve_chunk(chunk.targets_m, chunk.sqrt_w, chunk.filled)


def solve_then(problem: IKProblem, then, chunk: ChunkInput) -> tuple[ChunkResult, object]:
    """(the chunk's result, then(chunk, result)); then None gives None."""
    result = solve_chunk(problem, chunk)
    return result, None if then is None else then(chunk, result)


def solve_recording(problem: IKProblem, then, chunk: ChunkInput):
    """((result, then's), warnings): solve_then with the warnings it raised, which the
    process that writes the outputs raises again (worker_warnings.reraise)."""
    return recording_warnings(solve_then, problem, then, chunk)


# This process's ThreadpoolController and the number of modules loaded when it was made:
# finding the BLAS libraries takes 1-8 ms (more with more libraries loaded), limiting them
# then 20 us. A module imported since may have loaded another BLAS: found again then.
_BLAS: list = [None, -1]


def one_blas_thread():
    """The per-frame matrices are tiny: BLAS threads only contend with the other workers
    (two processes x two OpenBLAS threads on two cores ran 30x slower). A context manager:
    BLAS libraries on one thread inside it."""
    if _BLAS[1] != len(sys.modules):
        _BLAS[:] = [ThreadpoolController(), len(sys.modules)]
    return _BLAS[0].limit(limits=1, user_api="blas")
