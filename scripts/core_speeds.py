"""How fast each core of this machine runs, alone and beside the other, round after round.

A fixed pure-Python loop (no memory traffic to share) pinned to each core in turn, then to
both at once. On a virtual machine whose cores the host shares, a core slows down by up to
a half in spells of seconds, with no steal time counted: whatever runs on it then, one of
our IK workers or `ik`'s own process, runs slower by as much. The figure of 2 processes
against 1 of a short trial (scripts/bench_vs_opensim.py) depends on these spells; this
script shows them.
Usage: .venv/bin/python scripts/core_speeds.py [--rounds 10]
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import time

LOOP = 3_000_000  # about 0.16 s on one core of this machine when it is not slowed


def _spin(core: int, barrier, results) -> None:
    """Time the loop pinned to `core` (s), starting when every process is ready."""
    os.sched_setaffinity(0, {core})
    if barrier is not None:
        barrier.wait()
    t0 = time.perf_counter()
    x = 0
    for i in range(LOOP):
        x += i * i % 7
    results.put((core, time.perf_counter() - t0))


def _run(cores: tuple[int, ...]) -> dict[int, float]:
    context = multiprocessing.get_context("spawn")
    barrier = context.Barrier(len(cores)) if len(cores) > 1 else None
    results = context.Queue()
    processes = [context.Process(target=_spin, args=(c, barrier, results)) for c in cores]
    for process in processes:
        process.start()
    found = dict(results.get(timeout=60) for _ in processes)
    for process in processes:
        process.join()
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=10)
    args = parser.parse_args(argv)
    cores = sorted(os.sched_getaffinity(0))[:2]
    if len(cores) < 2:
        print("core_speeds: needs two cores", file=sys.stderr)
        return 1
    print(f"loop seconds on cores {cores[0]} and {cores[1]}: alone each, then both at once")
    for _ in range(args.rounds):
        alone = {c: _run((c,))[c] for c in cores}
        both = _run(tuple(cores))
        a, b = (f"{alone[c]:.3f}/{both[c]:.3f}" for c in cores)
        print(f"{time.strftime('%H:%M:%S')} core {cores[0]} {a} s, core {cores[1]} {b} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
