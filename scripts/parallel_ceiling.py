"""What two processes can give on this machine: our IK solve alone, then two copies at once.

Two copies of the same CPU-bound solve, each on its own trial copy, share nothing but the
machine; their slowdown against one alone bounds what any split of one trial over two
processes can reach (2 x alone / together). Prints both times and that ceiling.
Usage: .venv/bin/python scripts/parallel_ceiling.py TRIAL SUBJECT_DIR [--repeats 5]
(bench_vs_opensim.py calls it on its trial.)
"""

from __future__ import annotations

import argparse
import multiprocessing
import sys
from pathlib import Path


def _solve_seconds(trial: str, subject_dir: str, repeats: int, barrier, results) -> None:
    """Put the fastest of `repeats` solves of the trial (s) in `results`, the solves
    starting once every copy has loaded and warmed up (`barrier`)."""
    from roofing_pipeline.ik.problem import build_ik_problem
    from roofing_pipeline.ik.settings import IKSettings
    from roofing_pipeline.ik.trial import solve_trial
    from roofing_pipeline.markers.io import read_markers
    from roofing_pipeline.subject.folder import load_subject

    subject = load_subject(subject_dir)
    markers = read_markers(trial)
    problem = build_ik_problem(subject.human, subject.markerset, IKSettings(workers=1))
    solve_trial(problem, markers, workers=1)  # warm: compiled code loaded, pages touched
    barrier.wait()
    results.put(min(solve_trial(problem, markers, workers=1).solve_seconds for _ in range(repeats)))


def _copies(n: int, trial: Path, subject_dir: Path, repeats: int) -> list[float]:
    context = multiprocessing.get_context("spawn")
    barrier, results = context.Barrier(n), context.Queue()
    args = (str(trial), str(subject_dir), repeats, barrier, results)
    processes = [context.Process(target=_solve_seconds, args=args) for _ in range(n)]
    for process in processes:
        process.start()
    found = [results.get(timeout=600) for _ in processes]
    for process in processes:
        process.join()
    return found


def measure(trial: Path, subject_dir: Path, *, repeats: int = 5) -> dict:
    """Seconds of one solve alone and of each of two at once, and the ceiling they imply."""
    (alone,) = _copies(1, trial, subject_dir, repeats)
    pair = _copies(2, trial, subject_dir, repeats)
    return {"alone_s": alone, "together_s": pair, "ceiling": 2 * alone / max(pair)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("trial", type=Path)
    parser.add_argument("subject", type=Path)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    found = measure(args.trial, args.subject, repeats=args.repeats)
    a, (b, c) = found["alone_s"], found["together_s"]
    print(
        f"solve alone {a:.3f} s; two at once {b:.3f} s and {c:.3f} s "
        f"({100 * (max(b, c) / a - 1):.0f} % slower): 2 processes can reach "
        f"{found['ceiling']:.2f}x one on this machine"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
