"""Benchmark refusals: time and peak memory of `markers inspect` on hostile C3D files.

Usage: python scripts/bench_bad_c3d.py [--code DIR] [--cap-gb 8] [--rounds 3]

Makes, from the shared pycgm static (2.7 MB; Vicon Nexus, 179 points, 69 analog channels),
the faults of c3d.org's hostile samples: a corrupt parameter section (POINT:DESCRIPTIONS
claiming 255^4 characters, as bad_parameter_section.c3d does 12.6 GB's worth), a big-endian
(SGI) copy of a file whose analog channels have no ANALOG:OFFSET (ezc3d: signal 11), and a
record with a negative description length (a 4 GB request). Each is given to `roofing-pipeline
markers inspect` in a fresh process tree, `--rounds` times, with the package at `--code`
(default: this checkout; give the main checkout for the figures before the fix); then, for a
checkout with the bounded reader, to ezc3d alone in that reader, the checks before it
bypassed (what the bound does to what the checks would miss). The tree's address space is
capped at `--cap-gb` so that a runaway read cannot take the machine. Prints
the exit code, the wall time and the largest resident set of the tree (the command and every
process it started), and the bound the reader enforces (markers.c3d_sandbox.read_limits).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data" / "real"
sys.path.insert(0, str(REPO))

from roofing_pipeline.markers.c3d_bytes import (  # noqa: E402
    MIPS,
    parameter_records,
    swap_byte_order,
)
from roofing_pipeline.markers.c3d_sandbox import read_limits  # noqa: E402

# Runs one command and prints its tree's peak RSS: the rusage of waited descendants rolls up.
_MEASURE = """
import json, resource, subprocess, sys, time
cap = int(sys.argv[1])
resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
t0 = time.perf_counter()
done = subprocess.run(sys.argv[2:], capture_output=True, text=True)
seconds = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024
print(json.dumps({"code": done.returncode, "s": seconds, "peak": peak,
                  "err": done.stderr.strip().splitlines()[-1:]}))
"""


def _record(blob: bytes, group: str, name: str):
    (found,) = [
        r for r in parameter_records(blob, endian="<") if (r.group, r.name) == (group, name)
    ]
    return found


def hostile_files(folder: Path) -> dict[str, Path]:
    """The hostile copies of the pycgm static, written into `folder`."""
    blob = (SHARED / "pycgm" / "Static_trial.c3d").read_bytes()
    out = {"pycgm static as shipped": SHARED / "pycgm" / "Static_trial.c3d"}
    claims = bytearray(blob)
    record = _record(blob, "POINT", "DESCRIPTIONS")
    at = record.data_offset - len(record.dims) - 2
    claims[at : at + 6] = bytes([0xFF, 4, 255, 255, 255, 255])
    out["corrupt parameter section (255^4)"] = folder / "bad_parameter_section.c3d"
    no_offset = bytearray(blob)
    record = _record(blob, "ANALOG", "OFFSET")
    no_offset[record.name_offset : record.name_offset + 6] = b"OFFSEX"
    swapped = swap_byte_order(bytes(no_offset), source_endian="<", processor=MIPS)
    out["big-endian, no ANALOG:OFFSET"] = folder / "sgi_no_offset.c3d"
    description = bytearray(blob)
    record = _record(blob, "POINT", "UNITS")
    description[record.data_offset + 2] = 0xB7  # after "mm": a length of -73
    out["negative description length"] = folder / "description.c3d"
    for path, data in zip(list(out.values())[1:], (claims, swapped, description), strict=True):
        path.write_bytes(bytes(data))
    (folder / "no_offset.c3d").write_bytes(bytes(no_offset))
    return out


def bounded_only_files(folder: Path) -> dict[str, Path]:
    """The faults in little-endian files, as ezc3d reads them itself (hostile_files first)."""
    return {
        "corrupt parameter section (255^4)": folder / "bad_parameter_section.c3d",
        "no ANALOG:OFFSET": folder / "no_offset.c3d",
        "negative description length": folder / "description.c3d",
    }


# ezc3d alone in the bounded reader, the checks before it bypassed: the bound behind them.
_BOUNDED_ONLY = """
import sys
from pathlib import Path
from roofing_pipeline.errors import InputFileError
from roofing_pipeline.markers.c3d_sandbox import read_limits, run_ezc3d
path = Path(sys.argv[1])
try:
    run_ezc3d(path, limits=read_limits(path.stat().st_size))
except InputFileError as exc:
    sys.exit(f"roofing-pipeline: error: {exc}")
"""


def measure(path: Path, *, code: Path, cap_bytes: int, bounded_only: bool = False) -> dict:
    env = dict(os.environ, PYTHONPATH=str(code))
    command = [sys.executable, "-m", "roofing_pipeline.cli", "markers", "inspect", str(path)]
    if bounded_only:
        command = [sys.executable, "-c", _BOUNDED_ONLY, str(path)]
    done = subprocess.run(
        [sys.executable, "-c", _MEASURE, str(cap_bytes), *command],
        capture_output=True,
        text=True,
        env=env,
        cwd=code,  # `-m` puts the working folder first on the path
        check=True,
    )
    return json.loads(done.stdout)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--code", type=Path, default=REPO, help="checkout to run")
    parser.add_argument("--cap-gb", type=float, default=8.0, help="address-space cap (GB)")
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    cap = int(args.cap_gb * 1e9)
    print(f"code: {args.code}; address space capped at {args.cap_gb:g} GB")
    with tempfile.TemporaryDirectory() as tmp:
        files = hostile_files(Path(tmp))
        cases = [(what, path, False) for what, path in files.items()]
        if (Path(args.code) / "roofing_pipeline" / "markers" / "c3d_sandbox.py").is_file():
            cases += [(f"{what}, ezc3d alone in the bounded reader", path, True)
                      for what, path in bounded_only_files(Path(tmp)).items()]  # fmt: skip
        for what, path, bounded_only in cases:
            size = path.stat().st_size
            limits = read_limits(size)
            runs = [
                measure(path, code=args.code, cap_bytes=cap, bounded_only=bounded_only)
                for _ in range(args.rounds)
            ]
            seconds = ", ".join(f"{r['s']:.2f}" for r in runs)
            peaks = ", ".join(f"{r['peak'] / 2**20:.0f}" for r in runs)
            print(f"\n{what} ({size / 1e3:.0f} kB; bound {limits.memory_bytes / 2**20:.0f} MiB "
                  f"beyond the reader's start, {limits.cpu_s} s CPU)")  # fmt: skip
            print(f"  exit {sorted({r['code'] for r in runs})}; seconds {seconds}; "
                  f"peak RSS MiB {peaks}")  # fmt: skip
            print(f"  {(runs[-1]['err'] or [''])[0][:160]}")


if __name__ == "__main__":
    main()
