"""Solve a whole trial chunk by chunk, in parallel processes when there are several chunks."""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import multiprocessing
import pickle
import time
import uuid
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
from threadpoolctl import threadpool_limits

from roofing_pipeline.errors import SolverError
from roofing_pipeline.ik.core import IKProblem
from roofing_pipeline.ik.track import ChunkResult, TrialTracker, frame_weights
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.worker_warnings import recording_warnings, reraise


@dataclass(frozen=True)
class ChunkInput:
    """What a worker needs for one chunk: frames [start, stop) of the trial's marker arrays
    and their times (s)."""

    start: int
    targets_m: np.ndarray
    sqrt_w: np.ndarray
    filled: np.ndarray
    time_s: np.ndarray


# The last problem's tracker: made once per process (its solvers and their buffers take
# milliseconds), reset for every chunk, since every chunk starts cold.
_TRACKER: list = [None, None]


def _solve(problem: IKProblem, chunk: ChunkInput) -> ChunkResult:
    if _TRACKER[0] is not problem:
        _TRACKER[:] = [problem, TrialTracker(problem)]
    tracker = _TRACKER[1]
    tracker.reset()
    return tracker.solve_chunk(chunk.targets_m, chunk.sqrt_w, chunk.filled)


def _one_blas_thread():
    """The per-frame matrices are tiny: BLAS threads only contend with the other workers
    (two processes x two OpenBLAS threads on two cores ran 30x slower). Set once per process
    or solve: finding the BLAS libraries takes 8 ms."""
    return threadpool_limits(limits=1, user_api="blas")


# A worker process's copy of the problem, unpickled from the first chunk that brings it rather
# than from every chunk: unpickling reloads the compiled code and rebuilds the solver's layout
# (2 ms, 15% of a 250-frame chunk's solve). The pool starts before the problem exists (while
# the trial is read), so the problem travels with the chunks, pickled once, 22 kB.
_WORKER: dict = {}


def _start_worker() -> None:
    _one_blas_thread()  # for the life of the worker


def _solve_then(problem: IKProblem, then, chunk: ChunkInput) -> tuple[ChunkResult, object]:
    result = _solve(problem, chunk)
    return result, None if then is None else then(chunk, result)


def _solve_in_worker(token: str, job_bytes: bytes, chunk: ChunkInput):
    """((result, then's), warnings): a worker's warnings are raised again in the caller
    (_collect). job_bytes: the pickled (problem, then)."""
    if _WORKER.get("token") != token:
        problem, then = pickle.loads(job_bytes)
        _WORKER.update(token=token, problem=problem, then=then)
    return recording_warnings(_solve_then, _WORKER["problem"], _WORKER["then"], chunk)


class ChunkPool:
    """Worker processes for a trial's chunks, started ahead of the solve (by `ik` while it
    reads and cleans the trial: a spawned worker takes 0.2-0.5 s to start). This process
    solves chunks too, so the pool has `workers - 1` processes. A context manager."""

    def __init__(self, workers: int) -> None:
        self.size = max(workers - 1, 1)
        self._pool = cf.ProcessPoolExecutor(
            max_workers=self.size,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_start_worker,
        )
        self.started = [self._pool.submit(_worker_started) for _ in range(self.size)]

    def submit(self, *args) -> cf.Future:
        return self._pool.submit(*args)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> ChunkPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def trial_arrays(problem: IKProblem, markers: MarkerTrajectories):
    """Targets (F, M, 3), sqrt weights and filled mask (F, M) in the problem's marker order.

    Markers of the set that the trial lacks are missing in every frame (weight 0).
    """
    shared = [n for n in problem.marker_names if n in markers.labels]
    source = markers.metadata.source_file or "trial"
    if not shared:
        trial_names, set_names = ", ".join(markers.labels[:5]), ", ".join(problem.marker_names[:5])
        raise SolverError(
            f"{source}: no marker shares a name with the marker set "
            f"(trial: {trial_names}...; set: {set_names}...)"
        )
    F, M = markers.n_frames, problem.n_markers
    targets = np.full((F, M, 3), np.nan)
    filled = np.zeros((F, M), dtype=bool)
    for k, name in enumerate(problem.marker_names):
        if name in markers.labels:
            j = markers.index(name)
            targets[:, k] = markers.positions_m[:, j]
            filled[:, k] = markers.filled[:, j]
    valid = np.all(np.isfinite(targets), axis=2)
    if not valid.any():
        raise SolverError(f"{source}: every marker is missing in every frame")
    return targets, frame_weights(problem, valid, filled), filled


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
    """The trial cut into chunks of `settings.chunk_frames` frames."""
    targets, sqrt_w, filled = trial_arrays(problem, markers)
    time_s, step = markers.time_s, problem.settings.chunk_frames
    for start in range(0, markers.n_frames, step):
        stop = min(start + step, markers.n_frames)
        rows = slice(start, stop)
        yield ChunkInput(start, targets[rows], sqrt_w[rows], filled[rows], time_s[rows])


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
) -> Iterator[tuple[int, ChunkResult, object]]:
    """solve_chunks' (first frame, result), plus then(chunk input, result), computed by the
    process that solved the chunk (a picklable callable; None gives None): a chunk's outputs
    made in the workers leave this process, which writes them, less to do."""
    workers = pool.size + 1 if pool else problem.settings.workers if workers is None else workers
    chunks = iter_chunks(problem, markers)
    n_chunks = -(-markers.n_frames // problem.settings.chunk_frames)
    if workers <= 1 or n_chunks <= 1 or markers.n_frames < problem.settings.min_parallel_frames:
        with _one_blas_thread():
            for chunk in chunks:
                yield _collect((chunk, _solve_then(problem, then, chunk)), on_frames)
        return
    # a pool given to us stays open for its owner; ours is closed when the trial is done
    owned = contextlib.nullcontext(pool) if pool else ChunkPool(min(workers, n_chunks))
    with _one_blas_thread(), owned as used:
        # Eight chunks out per worker: this process also writes every output, so it solves
        # only what the workers leave (2 out: 1.2-1.4x one process; 8 out: 1.4-1.6x on 2
        # cores).
        yield from _in_order(used, problem, then, chunks, 8 * used.size, on_frames)


def _in_order(pool: ChunkPool, problem, then, chunks, window: int, on_frames):
    """Chunk results in frame order, `window` chunks in the pool at most. This process
    solves the next chunk itself until a worker is up and whenever `window` are out. Every
    chunk starts cold, so who solves it does not change its result."""
    token, job_bytes = uuid.uuid4().hex, pickle.dumps((problem, then))
    # (chunk, its result or the future of it): the chunk kept to take it back (_take_back)
    pending: deque[tuple[ChunkInput, cf.Future | tuple]] = deque()
    for chunk in chunks:
        # Results back are handed on (memory stays bounded on long trials).
        while pending and (len(pending) >= 2 * window or _done(pending[0][1])):
            yield _collect(pending.popleft(), on_frames)
        out = sum(isinstance(p, cf.Future) for _, p in pending)
        if any(f.done() for f in pool.started) and out < window:
            pending.append((chunk, pool.submit(_solve_in_worker, token, job_bytes, chunk)))
        else:
            pending.append((chunk, _solve_then(problem, then, chunk)))
    while pending:
        # The trial's last chunks: rather than wait for the workers' queue, this process
        # takes back the chunks they have not started (up to `window` of them otherwise
        # kept it idle at the end: 60-120 ms of a 6000-frame trial's 0.45 s).
        if not _done(pending[0][1]) and _take_back(pending, problem, then):
            continue
        yield _collect(pending.popleft(), on_frames)


def _take_back(pending: deque, problem, then) -> bool:
    """Solve here the last chunk of `pending` still queued for the pool (cancelled there);
    False when every one has started."""
    for k in range(len(pending) - 1, -1, -1):
        chunk, item = pending[k]
        if isinstance(item, cf.Future) and item.cancel():
            pending[k] = (chunk, _solve_then(problem, then, chunk))
            return True
    return False


def _worker_started() -> None:
    """A no-op task: done once a worker process has started."""


def _done(item: cf.Future | tuple) -> bool:
    return not isinstance(item, cf.Future) or item.done()


def _collect(item: tuple[ChunkInput, cf.Future | tuple], on_frames):
    """(first frame, result, then's) of a pending (chunk, result or future)."""
    chunk, value = item
    result, extra = reraise(value.result()) if isinstance(value, cf.Future) else value
    if on_frames:
        on_frames(len(result.flags))
    return chunk.start, result, extra


def join_chunks(parts: list):
    """Consecutive records of a chunk each (ChunkResult, PoseOutputs: dataclasses of
    per-frame arrays) as one."""
    if len(parts) == 1:
        return parts[0]
    fields = type(parts[0]).__dataclass_fields__
    return type(parts[0])(**{name: _join([getattr(p, name) for p in parts]) for name in fields})


def _join(values: list):
    """Records (dataclasses of per-frame arrays, nested ones too) or arrays, concatenated."""
    if dataclasses.is_dataclass(values[0]):
        return join_chunks(values)
    return np.concatenate(values)


def batched(chunks: Iterator[tuple], *, min_frames: int) -> Iterator[tuple]:
    """Chunks of (first frame, record, ...) joined into batches of at least `min_frames`
    frames (the last may be shorter), for outputs whose cost is mostly per call (HDF5,
    NumPy per joint); a record of None stays None."""
    start, parts, frames = 0, [], 0
    for first, *records in chunks:
        if not parts:
            start = first
        parts.append(records)
        frames += len(records[0].flags)
        if frames >= min_frames:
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
