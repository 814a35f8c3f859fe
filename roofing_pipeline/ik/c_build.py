"""C libraries built with the system compiler, once per machine: where they are cached, how
a source becomes a shared library, and the C sources shipped in this package.

A library is named by a hash of its source and flags (and, for -march=native code, of the
CPU: a cache shared between machines keeps one per kind of CPU). A cache folder that cannot
be written falls back to a temporary one, with a warning.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from importlib import resources
from pathlib import Path

from roofing_pipeline.errors import SolverError


def default_cache_dir() -> Path:
    """Where compiled IK libraries are kept ($ROOFING_PIPELINE_CACHE or ~/.cache)."""
    root = os.environ.get("ROOFING_PIPELINE_CACHE") or Path.home() / ".cache"
    return Path(root) / "roofing-pipeline" / "ik"


def writable_cache_dir(cache_dir: Path) -> Path:
    """`cache_dir` if a library can be written there, else a temporary cache (with a
    warning): a read-only home or $ROOFING_PIPELINE_CACHE costs a compile per run, not a run."""
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".probe.", suffix=".tmp", dir=cache_dir)
    except OSError as exc:
        fallback = Path(tempfile.gettempdir()) / f"roofing-pipeline-ik-{os.getuid()}"
        if fallback.resolve() == cache_dir.resolve():
            raise SolverError(
                f"{cache_dir}: cannot write compiled IK code: {exc.strerror}"
            ) from exc
        warnings.warn(
            f"IK cache folder {cache_dir} is not writable ({exc.strerror or exc}); compiled "
            f"code goes to the temporary cache {fallback} (set ROOFING_PIPELINE_CACHE)",
            stacklevel=3,
        )
        return writable_cache_dir(fallback)
    os.close(fd)
    os.unlink(probe)
    return cache_dir


def build_library(name: str, source: str, cache_dir: Path, optimise: str = "-O2") -> Path:
    """The shared library of C `source`, compiled once and cached by a hash of the source.

    optimise: the compiler's flags, space-separated."""
    library = _library_path(name, source, cache_dir, optimise)
    if library.is_file():
        return library
    compiler = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if compiler is None:
        raise SolverError("no C compiler found (set CC)")
    writable = writable_cache_dir(cache_dir)
    if writable != cache_dir:
        return build_library(name, source, writable, optimise)
    partial = library.with_suffix(f".{os.getpid()}.tmp")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp, f"{name}.c")
        path.write_text(source)
        cmd = [compiler, *optimise.split(), "-shared", "-fPIC", "-o", str(partial), str(path)]
        done = subprocess.run([*cmd, "-lm"], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        partial.unlink(missing_ok=True)
        raise SolverError(f"compiling {name} failed: {done.stderr.strip()[:200]}")
    os.replace(partial, library)
    return library


def build_first_library(name: str, source: str, cache_dir: Path, flags: tuple[str, ...]) -> Path:
    """build_library with the first of `flags` (each a space-separated set) that this
    compiler accepts: a set already built is taken before any is tried, so a rejected set
    costs one failed compile per machine, not one per run."""
    for optimise in flags:
        library = _library_path(name, source, cache_dir, optimise)
        if library.is_file():
            return library
    for optimise in flags[:-1]:
        try:
            return build_library(name, source, cache_dir, optimise)
        except SolverError:
            continue
    return build_library(name, source, cache_dir, flags[-1])


def _library_path(name: str, source: str, cache_dir: Path, optimise: str) -> Path:
    # -march=native code runs only on CPUs like this one: a cache shared between machines
    # (a network home) keeps one library per kind of CPU
    machine = f"{_cpu_signature()}\n" if "native" in optimise else ""
    digest = hashlib.sha256(f"{optimise}\n{machine}{source}".encode()).hexdigest()[:20]
    return cache_dir / f"{name}_{digest}.so"


def _cpu_signature() -> str:
    """The CPU's model and instruction-set flags (Linux), else the machine's name."""
    import platform

    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return platform.machine() + platform.processor()
    keys = ("model name", "flags", "Features", "CPU part")
    lines = {line.split(":")[0].strip(): line for line in text.splitlines() if ":" in line}
    return "\n".join(lines.get(k, "") for k in keys) + platform.machine()


def package_c_source(name: str) -> str:
    """A C source shipped in this package (roofing_pipeline/ik/NAME)."""
    return resources.files("roofing_pipeline.ik").joinpath(name).read_text()
