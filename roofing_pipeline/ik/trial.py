"""Solve a whole trial chunk by chunk, in parallel processes when there are several chunks."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.errors import SolverError
from roofing_pipeline.ik.chunks import (
    ChunkInput,
    TrialInputs,
    chunk_bounds,
    one_blas_thread,
    solve_then,
)
from roofing_pipeline.ik.core import IKProblem
from roofing_pipeline.ik.pool import ChunkPool, solve_in_pool
from roofing_pipeline.ik.shared_files import TrialShape
from roofing_pipeline.ik.track import ChunkResult, frame_weights
from roofing_pipeline.markers.trajectories import MarkerTrajectories, finite_points


def trial_arrays(problem: IKProblem, markers: MarkerTrajectories):
    """Targets (F, M, 3), sqrt weights and filled mask (F, M) in the problem's marker order.

    Markers of the set that the trial lacks are missing in every frame (weight 0).
    """
    inputs = trial_inputs(problem, markers)
    return inputs.targets_m, inputs.sqrt_w, inputs.filled


def check_trial(problem: IKProblem, markers: MarkerTrajectories) -> None:
    """SolverError naming the trial when it shares no marker with the set, or has none."""
    source = markers.metadata.source_file or "trial"
    if not any(n in markers.labels for n in problem.marker_names):
        trial_names, set_names = ", ".join(markers.labels[:5]), ", ".join(problem.marker_names[:5])
        raise SolverError(
            f"{source}: no marker shares a name with the marker set "
            f"(trial: {trial_names}...; set: {set_names}...)"
        )
    used = (markers.index(n) for n in problem.marker_names if n in markers.labels)
    if not any(finite_points(markers.positions_m[:, j]).any() for j in used):
        raise SolverError(f"{source}: every marker is missing in every frame")


def fill_inputs(
    problem: IKProblem, markers: MarkerTrajectories, out: TrialInputs, frames: slice
) -> None:
    """Write the trial's solver inputs of `frames` into out (arrays of the whole trial's
    shape): the marker-set order, NaN and weight 0 for markers the trial lacks."""
    targets = out.targets_m[frames]
    targets[:] = np.nan
    filled = out.filled[frames]
    filled[:] = False
    for k, name in enumerate(problem.marker_names):
        if name in markers.labels:
            j = markers.index(name)
            targets[:, k] = markers.positions_m[frames, j]
            filled[:, k] = markers.filled[frames, j]
    out.sqrt_w[frames] = frame_weights(problem, finite_points(targets), filled)
    out.time_s[frames] = markers.time_s[frames]


def trial_inputs(problem: IKProblem, markers: MarkerTrajectories) -> TrialInputs:
    """The trial's solver inputs in memory (SolverError for a trial the set cannot solve)."""
    check_trial(problem, markers)
    F, M = markers.n_frames, problem.n_markers
    inputs = TrialInputs(
        np.empty((F, M, 3)),
        np.empty((F, M)),
        np.empty((F, M), bool),
        np.empty(F),
        problem.settings.chunk_frames,
    )
    fill_inputs(problem, markers, inputs, slice(None))
    return inputs


def no_frame_solved_reason(problem: IKProblem, markers: MarkerTrajectories) -> str:
    """Why tracking solved no frame of `markers`, from the root markers the frames hold."""
    _, sqrt_w, _ = trial_arrays(problem, markers)
    mask = problem.root_marker_mask
    names = ", ".join(n for n, r in zip(problem.marker_names, mask, strict=True) if r)
    most = int(np.count_nonzero((sqrt_w > 0) & mask, axis=1).max())
    warm = problem.settings.min_root_markers
    cold = max(warm, 3)
    source = markers.metadata.source_file or "trial"
    if most < cold:
        return (
            f"{source}: IK solved no frame: every frame misses root markers (at most {most} "
            f"of {names} present in a frame; the first frame solved needs {cold})"
        )
    return f"{source}: IK solved no frame, although frames hold {most} root markers ({names})"


def iter_chunks(problem: IKProblem, markers: MarkerTrajectories) -> Iterator[ChunkInput]:
    """The trial cut into chunks of `settings.chunk_frames` frames (chunks.chunk_bounds)."""
    inputs = trial_inputs(problem, markers)
    return (inputs.chunk(k) for k in range(inputs.n_chunks))


def solve_chunks(
    problem: IKProblem,
    markers: MarkerTrajectories,
    *,
    workers: int | None = None,
    on_frames: Callable[[int], None] | None = None,
    pool: ChunkPool | None = None,
) -> Iterator[tuple[int, ChunkResult]]:
    """Yield (first frame, result) per chunk, in frame order.

    workers: processes (default from the settings); 1 solves in this process.
    on_frames: called with the number of frames each time some are done (progress bars).
    pool: workers started already (their number replaces `workers`); else made here.
    """
    for start, result, _ in solve_chunks_then(
        problem, markers, None, workers=workers, on_frames=on_frames, pool=pool
    ):
        yield start, result


def solve_chunks_then(
    problem: IKProblem,
    markers: MarkerTrajectories,
    then: Callable[[ChunkInput, ChunkResult], object] | None,
    *,
    workers: int | None = None,
    on_frames: Callable[[int], None] | None = None,
    pool: ChunkPool | None = None,
    inputs: TrialInputs | None = None,
) -> Iterator[tuple[int, ChunkResult, object]]:
    """solve_chunks' (first frame, result), plus then(chunk input, result), computed by the
    process that solved the chunk (a picklable callable; None gives None): a chunk's outputs
    made in the workers leave this process, which writes them, less to do. inputs: the
    trial's trial_inputs, when the caller has them (solved in this process: not made again).
    """
    workers = _workers(problem, workers, pool)
    chunk_frames = problem.settings.chunk_frames
    bounds = chunk_bounds(markers.n_frames, chunk_frames)
    n_chunks = len(bounds) - 1
    if in_process(problem, markers, workers=workers, pool=pool):
        inputs = inputs or trial_inputs(problem, markers)
        with one_blas_thread():
            solved = ((k, solve_then(problem, then, inputs.chunk(k))) for k in range(n_chunks))
            yield from _handed_on(solved, bounds, on_frames)
        return
    check_trial(problem, markers)
    # a pool given to us stays open for its owner; ours is closed when the trial is done
    owned = contextlib.nullcontext(pool) if pool else ChunkPool(min(workers, n_chunks))
    with owned as used:
        window = WINDOW_CHUNKS_PER_PROCESS * (used.size + 1)
        shape = TrialShape(markers.n_frames, problem.n_markers, chunk_frames)
        fill = functools.partial(fill_inputs, problem, markers)
        solved = solve_in_pool(used, problem, then, shape, fill, window=window)
        yield from _handed_on(solved, bounds, on_frames)


def in_process(
    problem: IKProblem,
    markers: MarkerTrajectories,
    *,
    workers: int | None = None,
    pool: ChunkPool | None = None,
) -> bool:
    """Whether solve_chunks_then solves the trial in this process: one worker asked for, one
    chunk, or fewer frames than settings.min_parallel_frames (a pool's start costs more)."""
    n_chunks = len(chunk_bounds(markers.n_frames, problem.settings.chunk_frames)) - 1
    single = _workers(problem, workers, pool) <= 1 or n_chunks <= 1
    return single or markers.n_frames < problem.settings.min_parallel_frames


def _workers(problem: IKProblem, workers: int | None, pool: ChunkPool | None) -> int:
    """Processes that may solve: a pool's and this one, else `workers` or the settings'."""
    return pool.size + 1 if pool else problem.settings.workers if workers is None else workers


# Chunks past the last one written that may be solved, by any process: this process holds
# their outputs, 1 MB per 250-frame chunk.
WINDOW_CHUNKS_PER_PROCESS = 4


def _handed_on(solved, bounds: tuple[int, ...], on_frames):
    """(first frame, result, then's) of (chunk index, (result, then's)); bounds: the
    chunks' first frames (chunk_bounds)."""
    for k, (result, extra) in solved:
        if on_frames:
            on_frames(len(result.flags))
        yield bounds[k], result, extra


def join_chunks(parts: list):
    """Consecutive records of a chunk each (ChunkResult, PoseOutputs: dataclasses of
    per-frame arrays) as one."""
    if len(parts) == 1:
        return parts[0]
    fields = type(parts[0]).__dataclass_fields__
    return type(parts[0])(**{name: _join([getattr(p, name) for p in parts]) for name in fields})


def _join(values: list):
    """Records (dataclasses of per-frame arrays, nested ones too) or arrays, concatenated
    (fields that are None stay None; a number, a chunk's total such as its seconds, added)."""
    if values[0] is None:
        return None
    if dataclasses.is_dataclass(values[0]):
        return join_chunks(values)
    if isinstance(values[0], int | float):
        return sum(values)
    return np.concatenate(values)


def batched(
    chunks: Iterator[tuple], *, min_frames: int, alone_from: int | None = None
) -> Iterator[tuple]:
    """Chunks of (first frame, record, ...) joined into batches of at least `min_frames`
    frames (the last may be shorter), for outputs whose cost is mostly per call (HDF5,
    NumPy per joint); a record of None stays None.

    alone_from: a frame from which every chunk comes alone, the batch before ending there:
    the last chunks of a trial solved in parallel end in any order, and once the last is
    solved only the outputs of those after it in frame order are left, while the other
    processes wait (4-5 ms when they were 3 chunks in a batch, 2 alone).
    """
    start, parts, frames = 0, [], 0
    for first, *records in chunks:
        if not parts:
            start = first
        parts.append(records)
        frames += len(records[0].flags)
        if frames >= min_frames or (alone_from is not None and start + frames >= alone_from):
            yield start, *_joined(parts)
            parts, frames = [], 0
    if parts:
        yield start, *_joined(parts)


def _joined(parts: list[list]) -> list:
    columns = zip(*parts, strict=True)
    return [None if column[0] is None else join_chunks(list(column)) for column in columns]


@dataclass(frozen=True)
class TrialSolution:
    """A whole trial's chunk results joined, plus the solve time (s)."""

    result: ChunkResult
    solve_seconds: float


def solve_trial(problem: IKProblem, markers: MarkerTrajectories, **kwargs) -> TrialSolution:
    """All chunks of a trial joined in memory (for trials that fit; else use solve_chunks)."""
    t0 = time.perf_counter()
    joined = join_chunks([r for _, r in solve_chunks(problem, markers, **kwargs)])
    return TrialSolution(result=joined, solve_seconds=time.perf_counter() - t0)
