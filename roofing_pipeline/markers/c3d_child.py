"""The process that reads C3D files with ezc3d for markers.c3d_sandbox, each in a fork.

A standalone script (standard library, NumPy and ezc3d only, no package import), started
once per process that reads C3D files: `python c3d_child.py`. It imports ezc3d once, then
serves requests read from stdin, each a frame (8-byte little-endian length, then a pickle)
{"path": str, "data": bytes or None, "lenient": bool, "memory_bytes": int, "cpu_s": int,
"wall_s": float}. Each is read in a forked child that caps its own address space (its size
at the fork plus memory_bytes) and CPU time, then has ezc3d read `data` (the file's bytes
rewritten, in an anonymous memory file) or `path`; whatever the file does to ezc3d, a
crash, a runaway allocation or a loop ends that child only, and `wall_s` bounds its life.
The reply, on stdout, is the child's output passed on as it comes (frames of kind b"d",
a 1-byte kind before the length: the helper never holds it whole, so its own size stays
what it was, and so does the bound of the next child), then one frame of kind b"s":
{"status": "done" | "signal" | "exit" | "timeout", "code": int}. The output is the child's
pickle of {"ok": True, "parameters": {group: {name: value}}, "frame_rate": header rate,
"points": (4, P, F), "residuals": (1, P, F)} or {"ok": False, "error": text, "memory":
bool}. The server ends at the end of its stdin (its parent's exit).
"""

import os
import pickle
import resource
import select
import signal
import struct
import sys
import time

# The script's folder is the package's markers/ (io.py, labels.py, ...): NumPy and ezc3d must
# never import from it.
_HERE = os.path.dirname(os.path.abspath(__file__))
if sys.path and os.path.isdir(sys.path[0]) and os.path.samefile(sys.path[0], _HERE):
    del sys.path[0]

import ezc3d  # noqa: E402 - after the path is cleared

_LENGTH = struct.Struct("<Q")


def read_frame(fd: int) -> bytes | None:
    """The next frame's bytes from fd, None at its end."""
    head = _read_exactly(fd, _LENGTH.size)
    if head is None:
        return None
    body = _read_exactly(fd, _LENGTH.unpack(head)[0])
    if body is None:
        raise EOFError("frame cut short")
    return body


def _read_exactly(fd: int, n: int) -> bytes | None:
    chunks, left = [], n
    while left:
        chunk = os.read(fd, min(left, 1 << 24))
        if not chunk:
            return None
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def write_frame(fd: int, body: bytes, *, kind: bytes = b"") -> None:
    """A frame: `kind` (none for requests, 1 byte for replies), the length, the body."""
    _write_all(fd, kind + _LENGTH.pack(len(body)))
    _write_all(fd, body)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]


def _unnamed() -> int:
    import tempfile

    return os.dup(tempfile.TemporaryFile().fileno())


def _address_space() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")


def _plain(parameters) -> dict:
    """{group: {name: value}} of ezc3d's parameters (its metadata entries left out)."""
    out = {}
    for group, entries in parameters.items():
        if isinstance(entries, dict):
            out[group] = {
                name: entry["value"]
                for name, entry in entries.items()
                if isinstance(entry, dict) and "value" in entry
            }
    return out


def _read(request: dict) -> dict:
    source = request["path"]
    if request["data"] is not None:
        # A file without a name, gone with this process whatever ends it.
        fd = os.memfd_create("roofing-c3d") if hasattr(os, "memfd_create") else _unnamed()
        _write_all(fd, request["data"])
        source = f"/proc/self/fd/{fd}"
    c3d = ezc3d.c3d(source, ignore_bad_formatting=request["lenient"])
    data = c3d["data"]
    return {
        "ok": True,
        "parameters": _plain(c3d["parameters"]),
        "frame_rate": float(c3d["header"]["points"]["frame_rate"]),
        "points": data["points"],
        "residuals": data["meta_points"]["residuals"],
    }


def _child(request: dict, out: int) -> None:
    """In the fork: limits, the read, its pickle to `out`."""
    devnull = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):  # ezc3d prints to std::cout; the server's pipes are not ours
        os.dup2(devnull, fd)
    memory = _address_space() + request["memory_bytes"]
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))  # a crash leaves no core file behind
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    resource.setrlimit(resource.RLIMIT_CPU, (request["cpu_s"], request["cpu_s"] + 1))
    try:
        result = _read(request)
    except MemoryError:
        result = {"ok": False, "error": "out of memory", "memory": True}
    except Exception as exc:  # SWIG turns ezc3d's C++ exceptions into several types
        text = str(exc).replace(": iostream error", "").strip() or type(exc).__name__
        result = {"ok": False, "error": text, "memory": "bad_alloc" in text}
    _write_all(out, pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))


def _relay(fd: int, pid: int, wall_s: float, replies: int) -> dict:
    """Pass the output of the fork `pid` (read from fd) on to `replies`, killing the fork
    after wall_s; its {"status", "code"}."""
    deadline, timed_out = time.monotonic() + wall_s, False
    while True:
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            os.kill(pid, signal.SIGKILL)
            timed_out = True
            break
        chunk = os.read(fd, 1 << 20)
        if not chunk:
            break
        write_frame(replies, chunk, kind=b"d")
    os.close(fd)
    _, waited = os.waitpid(pid, 0)
    if timed_out:
        return {"status": "timeout", "code": 0}
    if os.WIFSIGNALED(waited):
        return {"status": "signal", "code": os.WTERMSIG(waited)}
    code = os.WEXITSTATUS(waited)
    return {"status": "done" if code == 0 else "exit", "code": code}


def serve(requests: int, replies: int) -> None:
    while True:
        frame = read_frame(requests)
        if frame is None:
            return
        request = pickle.loads(frame)
        wall_s = request["wall_s"]
        read_end, write_end = os.pipe()
        pid = os.fork()
        if pid == 0:
            code = 3
            try:
                os.close(read_end)
                _child(request, write_end)
                code = 0
            finally:
                os._exit(code)
        os.close(write_end)
        del request, frame  # the bytes of a rewritten file: not kept for the next fork
        status = _relay(read_end, pid, wall_s, replies)
        write_frame(replies, pickle.dumps(status), kind=b"s")


if __name__ == "__main__":
    serve(sys.stdin.fileno(), sys.stdout.fileno())
