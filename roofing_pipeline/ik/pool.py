"""Worker processes that solve a trial's chunks beside `ik`'s own process.

Every process takes the next free chunk of a window past the last one `ik` has written
(shared_files.Claims), whose inputs `ik` writes into shared files as the window moves on;
outputs come back through files, and only short messages through the pipes. Measured
against a process pool that was sent every chunk (6000-frame bench trial, 2 processes):
the worker had waited 8-12 ms between chunks and `ik`'s process for the worker's chunks,
20-30 ms at a time. `ik`'s process once took chunks from the window's back: its done chunks
then filled the window behind the worker's and the worker waited, 209 ms of a 48,000-frame
trial's 2.2 s.

Messages, each a tuple, a token second:
  to a worker: ("job", job token, path of the pickled (problem, then)),
  ("trial", token, job token, folder, chunk_frames), ("go", token), ("end", token),
  ("stop",); the folder holds the trial's files.
  from a worker: ("done", token, chunk, sizes, its CPU seconds on the trial so far),
  ("waiting", token),
  ("error", token, chunk, exception).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.connection
import pickle
import shutil
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

from roofing_pipeline.errors import SolverError
from roofing_pipeline.ik.chunks import (
    TrialInputs,
    one_blas_thread,
    prepare_tracker,
    solve_recording,
)
from roofing_pipeline.ik.shared_files import (
    SHM,
    Claims,
    TrialShape,
    create_inputs,
    folder_prefix,
    read_inputs,
    remove_stale_folders,
    ship,
    trial_folder,
    unship,
)
from roofing_pipeline.worker_warnings import reraise


class ChunkPool:
    """`workers - 1` worker processes (`ik`'s process solves chunks too), started ahead of
    the solve: a spawned worker takes 0.2-0.5 s to start, which `ik` spends reading and
    cleaning the trial. A context manager."""

    def __init__(self, workers: int) -> None:
        self.size = max(workers - 1, 1)
        context = multiprocessing.get_context("spawn")
        self.lock = context.Lock()
        self.connections, self._processes = [], []
        for _ in range(self.size):
            here, there = context.Pipe()
            process = context.Process(target=_worker_main, args=(there, self.lock), daemon=True)
            process.start()
            there.close()
            self.connections.append(here)
            self._processes.append(process)
        # what killed runs left, while the workers start
        for where in (SHM, Path(tempfile.gettempdir())):
            if where.is_dir():
                remove_stale_folders(where)
        self._jobs = Path(tempfile.mkdtemp(prefix=f"{folder_prefix()}jobs-"))
        self._job: tuple = (None, None, "")
        # chunks of the last trial solved by each worker (by index), and the CPU seconds
        # each spent on it up to its last chunk: ik_report.json's record of how parallel
        # a solve was
        self.worker_chunks: list[int] = [0] * self.size
        self.worker_cpu_s: list[float] = [0.0] * self.size

    def prepare(self, problem, then) -> str:
        """Hand the workers a job, (problem, then), ahead of its trials; its token. They
        load it while this process gets the trial ready: unpickled in a new worker, with
        the imports and compiled code it brings, and a tracker made, it took 25-35 ms."""
        if self._job[0] is problem and self._job[1] is then:
            return self._job[2]
        token = uuid.uuid4().hex
        path = self._jobs / f"job-{token}"
        path.write_bytes(pickle.dumps((problem, then)))
        if self._job[2]:  # a worker still to read the last job's message skips it
            (self._jobs / f"job-{self._job[2]}").unlink(missing_ok=True)
        self.send_all(("job", token, str(path)))
        self._job = (problem, then, token)
        return token

    def send(self, k: int, message: tuple) -> None:
        """Send worker k a message; SolverError naming it when it has ended."""
        try:
            self.connections[k].send(message)
        except OSError:
            raise SolverError(f"IK worker process {k + 1} ended unexpectedly") from None

    def send_all(self, message: tuple) -> None:
        for k in range(self.size):
            self.send(k, message)

    def close(self) -> None:
        for connection in self.connections:
            with contextlib.suppress(OSError):
                connection.send(("stop",))
        for process in self._processes:
            process.join(timeout=2.0)
            if process.is_alive():
                process.terminate()
                process.join()
        for connection in self.connections:
            connection.close()
        shutil.rmtree(self._jobs, ignore_errors=True)

    def __enter__(self) -> ChunkPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def solve_in_pool(
    pool: ChunkPool,
    problem,
    then,
    shape: TrialShape,
    fill: Callable[[TrialInputs, slice], None],
    *,
    window: int,
) -> Iterator[tuple[int, tuple]]:
    """(chunk index, (result, then's)) of every chunk, in order. This process and the
    workers solve the `window` chunks after the last one handed on, each the next free
    one; a worker's warnings are raised here.

    fill(inputs, frames): writes the trial's inputs of those frames into inputs (maps of
    the shared files, which this process reads too: the inputs are in RAM once); a chunk
    per worker before the workers are told of the trial, then each window's new chunks.
    """
    # BLAS limited once the workers have the trial (finding it can take 8 ms)
    with _PoolTrial(pool, problem, then, shape, fill) as run, one_blas_thread():
        done: dict[int, tuple] = {}
        n, handed = shape.n_chunks, 0
        ready = ceiling = run.ready_chunks
        while handed < n:
            top = min(n, handed + window)
            if ready < top:  # the inputs a window ahead (a call costs 0.3 ms), then the ceiling
                ahead = min(n, top + window)
                fill(run.inputs, slice(shape.bounds[ready], shape.bounds[ahead]))
                ready = ahead
            if ceiling < top:
                ceiling = top
                run.claims.set_ceiling(ceiling)
                run.wake_waiting()
            run.receive(done, block=False)
            if handed in done:
                yield handed, done.pop(handed)
                handed += 1
                continue
            k = run.claims.take()
            if k is not None:
                done[k] = reraise(solve_recording(problem, then, run.inputs.chunk(k)))
            else:  # every chunk up to the ceiling is taken: the next is a worker's
                run.receive(done, block=True)


class _PoolTrial:
    """One trial's shared files and the messages about it (a context manager that removes
    the files and lets the workers go, however the trial ends)."""

    def __init__(self, pool: ChunkPool, problem, then, shape: TrialShape, fill) -> None:
        self.pool, self.token = pool, uuid.uuid4().hex
        pool.worker_chunks, pool.worker_cpu_s = [0] * pool.size, [0.0] * pool.size
        self.folder = trial_folder(shape.nbytes)
        self.waiting: set[int] = set()
        try:
            self.inputs = create_inputs(self.folder, shape)
            # a chunk per worker to begin with: filling takes 3-4 us a frame
            self.ready_chunks = min(shape.n_chunks, pool.size)
            fill(self.inputs, slice(0, shape.bounds[self.ready_chunks]))
            self.claims = Claims(self.folder / "claims", pool.lock, n_chunks=shape.n_chunks)
            self.claims.set_ceiling(self.ready_chunks)  # before a worker looks
            job = pool.prepare(problem, then)
            pool.send_all(("trial", self.token, job, str(self.folder), shape.chunk_frames))
        except BaseException:
            shutil.rmtree(self.folder, ignore_errors=True)
            raise

    def receive(self, done: dict, *, block: bool) -> None:
        """Read the workers' messages (waiting for one if block), their chunks into done."""
        ready = multiprocessing.connection.wait(self.pool.connections, None if block else 0)
        for connection in ready:
            k = self.pool.connections.index(connection)
            while connection.poll():
                self._handle(k, _receive(connection, k), done)

    def _handle(self, k: int, message: tuple, done: dict) -> None:
        kind, token, *rest = message
        if token != self.token:  # from a trial given up
            return
        if kind == "done":
            chunk, sizes, cpu_s = rest
            done[chunk] = reraise(unship(self.folder / f"chunk-{chunk}", sizes))
            self.pool.worker_chunks[k] += 1
            self.pool.worker_cpu_s[k] = cpu_s
        elif kind == "waiting":
            self.waiting.add(k)
            self.wake_waiting()
        elif kind == "error":
            raise rest[1]

    def wake_waiting(self) -> None:
        if self.waiting and self.claims.any_free_below_ceiling():
            for k in self.waiting:
                self.pool.send(k, ("go", self.token))
            self.waiting.clear()

    def __enter__(self) -> _PoolTrial:
        return self

    def __exit__(self, *exc) -> None:
        self.claims.cancel()
        for connection in self.pool.connections:
            with contextlib.suppress(OSError):
                connection.send(("end", self.token))
        shutil.rmtree(self.folder, ignore_errors=True)


def _receive(connection, k: int) -> tuple:
    try:
        return connection.recv()
    except EOFError:
        raise SolverError(f"IK worker process {k + 1} ended unexpectedly") from None


def _worker_main(connection, lock) -> None:
    """A worker's life: jobs and trials as they come, until ("stop",) or the pipe closes."""
    one_blas_thread()  # for the life of the worker
    job: tuple = ("", None)  # (token, (problem, then) or the exception loading it raised)
    with contextlib.suppress(EOFError, KeyboardInterrupt):
        while True:
            message = connection.recv()
            if message[0] == "stop":
                return
            if message[0] == "job":
                job = (message[1], _load_job(Path(message[2])))
            elif message[0] == "trial":  # else the end of a trial this worker has left
                _, token, job_token, folder, chunk_frames = message
                if job[0] != job_token or isinstance(job[1], Exception):
                    failed = job[1] if job[0] == job_token else SolverError("no IK job")
                    connection.send(("error", token, -1, _picklable(failed)))
                    continue
                trial = (token, Path(folder), chunk_frames)
                if not _work_on_trial(connection, lock, trial, job[1]):
                    return


def _load_job(path: Path):
    """(problem, then) unpickled and its tracker made; or the exception that raised."""
    try:
        problem, then = pickle.loads(path.read_bytes())
        prepare_tracker(problem)
    except Exception as error:  # raised in ik's process with the first trial
        return SolverError(f"IK worker: the job would not load: {type(error).__name__}: {error}")
    return problem, then


def _work_on_trial(connection, lock, trial: tuple, job: tuple) -> bool:
    """Solve the trial's chunks from the front; False when told to stop. trial: (token,
    folder, chunk_frames); job: (problem, then)."""
    (token, folder, chunk_frames), (problem, then) = trial, job
    claims = Claims(folder / "claims", lock)
    inputs = read_inputs(folder, chunk_frames)
    cpu_start_s = time.process_time()
    while True:
        k = claims.take()
        if k is None and claims.finished():
            return True
        if k is None:  # below the ceiling all taken: this process moves it up
            connection.send(("waiting", token))
            reply = connection.recv()
            if reply[0] == "stop":
                return False
            if reply[0] == "end" and reply[1] == token:
                return True
            continue
        try:
            sizes = ship(solve_recording(problem, then, inputs.chunk(k)), folder / f"chunk-{k}")
        except Exception as error:  # raised again in ik's process
            connection.send(("error", token, k, _picklable(error)))
            return True
        connection.send(("done", token, k, sizes, time.process_time() - cpu_start_s))


def _picklable(error: Exception) -> Exception:
    try:
        pickle.loads(pickle.dumps(error))
    except Exception:  # whatever failed to pickle
        return SolverError(f"IK worker: {type(error).__name__}: {error}")
    return error
