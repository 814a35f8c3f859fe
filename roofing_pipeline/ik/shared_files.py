"""Files that `ik`'s process and its workers share: a trial's inputs, its chunk claims, and
chunk outputs, in RAM (/dev/shm) where there is room.

Arrays cross between processes as files mapped or read by each rather than pickled through
pipes: a 250-frame chunk's outputs (1 MB) took a worker 3-4 ms to pickle and push through
a pipe that `ik`'s process drained 64 kB at a time; through a file, 0.4-0.7 ms to write
and as much to read back.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roofing_pipeline.ik.chunks import TrialInputs, chunk_bounds

SHM = Path("/dev/shm")
_INPUTS = ("targets_m", "sqrt_w", "filled", "time_s")  # TrialInputs' arrays, file by file


FOLDER_PREFIX = "roofing-ik-"
# A folder is stale when its process is gone and nothing in it changed for this long (s):
# a live trial's folder changes with every chunk, and where /dev/shm is shared with other
# PID namespaces a process there may look gone from here.
STALE_AFTER_S = 60.0


def folder_prefix() -> str:
    """Prefix of this process's shared folders: it names the process, so that the folders of
    one that was killed can be told (remove_stale_folders)."""
    return f"{FOLDER_PREFIX}{os.getpid()}-"


def remove_stale_folders(where: Path) -> list[Path]:
    """Remove the shared folders in `where` of processes that no longer run (killed with
    SIGKILL, or by the machine running out of memory: their clean-up never ran, and in
    /dev/shm their files hold RAM until the next boot); the folders removed."""
    removed = []
    for folder in where.glob(f"{FOLDER_PREFIX}*-*"):
        pid = folder.name[len(FOLDER_PREFIX) :].split("-", 1)[0]
        if not pid.isdigit() or _running(int(pid)):
            continue
        with contextlib.suppress(OSError):  # gone meanwhile, or not ours to remove
            if folder.is_dir() and time.time() - folder.stat().st_mtime > STALE_AFTER_S:
                shutil.rmtree(folder)
                removed.append(folder)
    return removed


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def trial_folder(nbytes: int) -> Path:
    """A new folder for one trial's shared files: in /dev/shm when it has room for twice
    nbytes (containers often give it 64 MB), else in the temporary directory."""
    where = None
    if SHM.is_dir() and os.access(SHM, os.W_OK) and shutil.disk_usage(SHM).free > 2 * nbytes:
        where = SHM
    return Path(tempfile.mkdtemp(prefix=folder_prefix(), dir=where))


@dataclass(frozen=True)
class TrialShape:
    """A trial's size: frames, markers of the set, frames per chunk."""

    n_frames: int
    n_markers: int
    chunk_frames: int

    def arrays(self) -> dict[str, tuple[tuple[int, ...], type]]:
        """TrialInputs' arrays: name -> (shape, dtype)."""
        F, M = self.n_frames, self.n_markers
        f8 = np.float64
        specs = (((F, M, 3), f8), ((F, M), f8), ((F, M), np.bool_), ((F,), f8))
        return dict(zip(_INPUTS, specs, strict=True))

    @property
    def bounds(self) -> tuple[int, ...]:
        """First frames of the chunks, then n_frames (chunks.chunk_bounds)."""
        return chunk_bounds(self.n_frames, self.chunk_frames)

    @property
    def n_chunks(self) -> int:
        return len(self.bounds) - 1

    @property
    def nbytes(self) -> int:
        return sum(int(np.prod(s)) * np.dtype(t).itemsize for s, t in self.arrays().values())


def create_inputs(folder: Path, shape: TrialShape) -> TrialInputs:
    """A trial's inputs as writable maps of new files in folder, for the caller to fill."""
    arrays = {
        name: np.lib.format.open_memmap(folder / f"{name}.npy", mode="w+", dtype=t, shape=s)
        for name, (s, t) in shape.arrays().items()
    }
    return TrialInputs(**arrays, chunk_frames=shape.chunk_frames)


def read_inputs(folder: Path, chunk_frames: int) -> TrialInputs:
    """The trial's inputs as read-only maps of create_inputs' files."""
    arrays = {name: np.load(folder / f"{name}.npy", mmap_mode="r") for name in _INPUTS}
    return TrialInputs(**arrays, chunk_frames=chunk_frames)


class Claims:
    """Which chunks of a trial are taken, by whom it does not record: a file of int64
    [ceiling, cancelled, taken per chunk] mapped by every process, changed under one lock.

    Every process takes the first free chunk below the ceiling: the chunks whose inputs
    are written and whose outputs `ik`'s process may hold (it writes them in order).
    """

    def __init__(self, path: Path, lock, *, n_chunks: int | None = None) -> None:
        if n_chunks is not None:  # make the file
            np.zeros(2 + n_chunks, np.int64).tofile(path)
        self._table = np.memmap(path, dtype=np.int64, mode="r+")
        self._lock = lock

    def set_ceiling(self, ceiling: int) -> None:
        with self._lock:
            self._table[0] = ceiling

    def cancel(self) -> None:
        with self._lock:
            self._table[1] = 1

    def take(self) -> int | None:
        """The first free chunk below the ceiling, now taken; None when there is none or
        the trial is cancelled."""
        with self._lock:
            taken = self._table[2:]
            free = np.flatnonzero(taken[: self._table[0]] == 0)
            if self._table[1] or not len(free):
                return None
            taken[free[0]] = 1
            return int(free[0])

    def finished(self) -> bool:
        """Every chunk taken, or the trial cancelled: nothing left to wait for."""
        with self._lock:
            return bool(self._table[1] or np.all(self._table[2:]))

    def any_free_below_ceiling(self) -> bool:
        with self._lock:
            return bool(np.any(self._table[2:][: self._table[0]] == 0))


# Parts of a shipped file start at multiples of this (bytes): the arrays read back are
# aligned, as NumPy's own allocations are.
_ALIGN = 64


def _offsets(sizes: tuple[int, ...]) -> list[int]:
    """Where each part of a shipped file starts (bytes)."""
    offsets, at = [], 0
    for size in sizes:
        offsets.append(at)
        at = -(-(at + size) // _ALIGN) * _ALIGN
    return offsets


def ship(value, path: Path) -> tuple[int, ...]:
    """Write value to path (pickle protocol 5, arrays out of band, each part aligned); the
    sizes of its parts, which `unship` needs."""
    buffers: list[pickle.PickleBuffer] = []
    head = pickle.dumps(value, protocol=5, buffer_callback=buffers.append)
    parts = [memoryview(head), *(b.raw() for b in buffers)]
    sizes = tuple(part.nbytes for part in parts)
    with open(path, "wb") as fh:
        for part, at in zip(parts, _offsets(sizes), strict=True):
            fh.seek(at)
            fh.write(part)
    return sizes


def unship(path: Path, sizes: tuple[int, ...]):
    """The value `ship` wrote to path (its arrays aligned, writable, owned here); removes
    the file.

    Read into memory rather than mapped: mapping it copy-on-write was faster alone (0.5 ms
    a 250-frame chunk against 0.7, read and joined), but slower in `ik` on 2 processes
    (48,000 frames, 8 alternating rounds: 17766 frames/s median against 18958), the
    unmapping of every chunk's pages costing more there than the copy.
    """
    offsets = _offsets(sizes)
    total = offsets[-1] + sizes[-1]
    raw = np.empty(total + _ALIGN, np.uint8)
    data = raw[-raw.ctypes.data % _ALIGN :][:total]
    with open(path, "rb") as fh:
        fh.readinto(memoryview(data))
    path.unlink()
    view = memoryview(data)
    parts = [view[at : at + size] for at, size in zip(offsets, sizes, strict=True)]
    return pickle.loads(parts[0], buffers=parts[1:])
