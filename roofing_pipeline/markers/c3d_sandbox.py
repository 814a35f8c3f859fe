"""ezc3d run in a child process with bounded memory and time: a C3D can crash it, not us.

ezc3d is C++: a file it misreads can end the process with signal 11 or have it allocate
gigabytes before it gives up. c3d_checks refuses what is known to do that; this module is
the guarantee for the rest. A helper process (markers/c3d_child.py, a plain script that
imports NumPy and ezc3d once, about 0.1 s, at the first read of a process) forks a child
per file; the child caps its own address space and CPU time (`read_limits`), reads the file
and pickles the parameters and points back. Whatever happens to it, the command gets one
line naming the file. A byte-swapped copy (big-endian files) goes to the child in memory
(an anonymous memory file), so a failed read leaves no temporary file behind.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roofing_pipeline.errors import InputFileError

CHILD = Path(__file__).with_name("c3d_child.py")
MIB = 1 << 20
# The bound, from measurements of the child: a read grows by up to about 13x the file's size
# (ezc3d keeps every value as an object, then the arrays and their pickle; 637 MiB resident
# for 48 MB of points, 49 MiB for the 2.7 MB pycgm static), beyond the helper's ~100 MiB.
BASE_MEMORY_BYTES = 256 * MIB
MEMORY_PER_FILE_BYTE = 24
# ezc3d reads about 20 MB/s here (48 MB of points in 2.3 s): 5x slower is still within.
BASE_CPU_S = 5
CPU_S_PER_MB = 0.25
# The child's CPU budget is its own; the wall clock also waits for the machine.
WALL_FACTOR = 4


@dataclass(frozen=True)
class ReadLimits:
    """The most one read may cost: address space the child may add to what it had when it
    was forked (bytes), CPU time (s) and wall time (s) before it is ended."""

    memory_bytes: int
    cpu_s: int
    wall_s: float


def read_limits(size_bytes: int) -> ReadLimits:
    """The bound for a file of `size_bytes`: 256 MiB + 24 x its size of address space,
    5 s + 0.25 s per MB of CPU time, and four times that of wall time."""
    cpu = int(BASE_CPU_S + CPU_S_PER_MB * size_bytes / 1e6) + 1
    return ReadLimits(BASE_MEMORY_BYTES + MEMORY_PER_FILE_BYTE * size_bytes, cpu, WALL_FACTOR * cpu)


@dataclass(frozen=True)
class Ezc3dRead:
    """What ezc3d read: {group: {name: value}} parameters, the header's point rate (Hz),
    points (4, P, F) and residuals (1, P, F) as ezc3d lays them out."""

    parameters: dict
    frame_rate: float
    points: np.ndarray
    residuals: np.ndarray


_LENGTH = struct.Struct("<Q")
# The helper answers within a request's wall time; past this much more it is ended too.
_HELPER_GRACE_S = 30.0


class _Helper:
    """The reading helper of this process (started on first use, again after a fork or
    its death), one request at a time."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._proc: subprocess.Popen | None = None
        self._owner = 0

    def request(self, request: dict, *, wait_s: float) -> tuple[dict, bytearray] | None:
        """The helper's reply to `request`, ({"status", "code"}, the child's output), None
        when the helper died or hung."""
        with self._lock:
            proc = self._running()
            try:
                body = pickle.dumps(request, protocol=pickle.HIGHEST_PROTOCOL)
                proc.stdin.write(_LENGTH.pack(len(body)) + body)
                proc.stdin.flush()
                reply = _read_reply(proc.stdout.fileno(), time.monotonic() + wait_s)
            except (OSError, EOFError, TimeoutError):
                reply = None
            if reply is None:
                self.stop()
            return reply

    def _running(self) -> subprocess.Popen:
        if self._proc is None or self._proc.poll() is not None or self._owner != os.getpid():
            env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
            self._proc = subprocess.Popen(
                [sys.executable, str(CHILD)],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                env=env,
            )
            self._owner = os.getpid()
        return self._proc

    def stop(self) -> None:
        """End the helper: the end of its input, which it ends at, then a kill."""
        proc, self._proc = self._proc, None
        if proc is None or self._owner != os.getpid():
            return
        with contextlib.suppress(OSError):
            proc.stdin.close()
        try:
            proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        proc.stdout.close()


def _read_reply(fd: int, deadline: float) -> tuple[dict, bytearray] | None:
    """The child's output frames (kind b"d") up to the status frame (b"s"), from fd."""
    output = bytearray()
    while True:
        head = _read_exactly(fd, 1 + _LENGTH.size, deadline)
        body = None if head is None else _read_exactly(fd, _LENGTH.unpack(head[1:])[0], deadline)
        if body is None:
            return None
        if head[:1] == b"s":
            return pickle.loads(body), output
        output += body


def _read_exactly(fd: int, n: int, deadline: float) -> bytes | None:
    chunks, left = [], n
    while left:
        if not select.select([fd], [], [], max(deadline - time.monotonic(), 0.0))[0]:
            raise TimeoutError
        chunk = os.read(fd, min(left, 1 << 24))
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


_HELPER = _Helper()
atexit.register(_HELPER.stop)


def run_ezc3d(
    path: Path, *, data: bytes | None = None, lenient: bool = False, limits: ReadLimits
) -> Ezc3dRead:
    """ezc3d's reading of `path` (or of `data`, its bytes rewritten, errors still naming
    `path`) in a child process within `limits`; InputFileError (one line) for whatever
    ezc3d refuses, a crash, or a read that needs more memory or time than the bound.

    lenient: ezc3d's ignoreBadFormatting (records followed by slack, c3d_checks).
    """
    request = {
        "path": str(path),
        "data": data,
        "lenient": lenient,
        "memory_bytes": limits.memory_bytes,
        "cpu_s": limits.cpu_s,
        "wall_s": limits.wall_s,
    }
    reply = _HELPER.request(request, wait_s=limits.wall_s + _HELPER_GRACE_S)
    if reply is None:
        raise InputFileError(path, "the C3D reading helper stopped (it is restarted next time)")
    status, output = reply
    if status["status"] == "timeout":
        raise InputFileError(path, f"reading it took more than {limits.wall_s:g} s: refused")
    if status["status"] == "signal":
        raise InputFileError(path, _signal_problem(status["code"], limits))
    try:
        result = pickle.loads(output)
    except Exception:  # a child that died writing its output
        raise InputFileError(path, f"the C3D reader failed (exit {status['code']})") from None
    del output
    if not result["ok"]:
        if result["memory"]:
            raise InputFileError(path, _memory_problem(limits))
        raise InputFileError(path, f"ezc3d cannot read it: {result['error']}")
    return Ezc3dRead(
        result["parameters"], result["frame_rate"], result["points"], result["residuals"]
    )


def _memory_problem(limits: ReadLimits) -> str:
    return (
        f"reading it needs more than {limits.memory_bytes / MIB:.0f} MiB, more than its "
        "size justifies: refused (a corrupt C3D)"
    )


def _signal_problem(number: int, limits: ReadLimits) -> str:
    if number == signal.SIGXCPU:
        return f"reading it took more than {limits.cpu_s} s of CPU: refused (a corrupt C3D)"
    if number == signal.SIGABRT:  # what C++ does with a failed allocation it cannot throw
        return f"ezc3d aborted reading it (SIGABRT; {_memory_problem(limits)})"
    try:
        name = signal.Signals(number).name
    except ValueError:
        name = f"signal {number}"
    return f"ezc3d crashed reading it ({name}): the file is malformed in a way it does not check"
