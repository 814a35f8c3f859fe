"""Benchmark memory: `roofing-pipeline ik` on a 100,000-frame trial, peak resident memory.

Usage: python scripts/bench_ik_memory.py [--frames 100000] [--keep DIR]

Generates a long trial (hamner2010 markers on the generic model, a smooth whole-body motion,
2 mm noise) as a TRC (a C3D written by ezc3d holds at most 65535 frames), scales a subject
from a generated static trial, then runs the `ik` command in a child process and prints its
peak resident set size (the largest process of its tree) and its speed. The IK streams its
outputs chunk by chunk; the input markers are held in memory (frames x markers x 3 float64).
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from roofing_pipeline.markers.io import write_markers
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.markerset_io import load_markerset
from roofing_pipeline.model.scaling import model_marker_positions
from roofing_pipeline.subject.folder import scale_report, write_subject
from roofing_pipeline.subject.scale import scale_subject

sys.path.insert(0, str(Path(__file__).parent))
from bench_ik import smooth_motion


def _markers(human, markerset, q: np.ndarray, *, rng, rate_hz: float) -> MarkerTrajectories:
    names = markerset.names
    positions = np.empty((len(q), len(names), 3))
    for f, qf in enumerate(q):
        at = model_marker_positions(human, markerset, qf)
        positions[f] = [at[n] for n in names]
    positions += rng.normal(scale=0.002, size=positions.shape)
    return MarkerTrajectories(names, positions, rate_hz=rate_hz)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100_000)
    parser.add_argument("--keep", type=Path, help="work folder to keep (default: temporary)")
    args = parser.parse_args()
    rng = np.random.default_rng(4)
    human = build_human_model()
    markerset = load_markerset("hamner2010", model=human)
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        static_q = np.tile(human.neutral_q(p_lab_pelvis_m=np.array([0.0, 0.0, 1.0])), (200, 1))
        static = _markers(human, markerset, static_q, rng=rng, rate_hz=100.0)
        subject = scale_subject(static, markerset, generic=human)
        write_subject(
            subject, work / "subject", scale_report(subject, static_file="", static_sha256="")
        )
        t0 = time.perf_counter()
        q, _ = smooth_motion(human, frames=args.frames, rate_hz=100.0, seed=1)
        trial = write_markers(
            _markers(human, markerset, q, rng=rng, rate_hz=100.0), work / "long.trc"
        )
        n = len(markerset.names)
        print(f"generated {args.frames} frames x {n} markers in {time.perf_counter() - t0:.0f} s")
        cmd = [sys.executable, "-m", "roofing_pipeline.cli", "ik", str(trial)]
        cmd += ["--subject", str(work / "subject"), "-o", str(work / "trial"), "--no-progress"]
        t0 = time.perf_counter()
        done = subprocess.run(cmd, capture_output=True, text=True, check=False)
        seconds = time.perf_counter() - t0
        print(done.stdout.strip() or done.stderr.strip())
        peak_mib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        input_mib = args.frames * len(markerset.names) * 3 * 8 / 2**20
        print(f"ik wall time {seconds:.0f} s -> {args.frames / seconds:.0f} frames/s end to end")
        print(f"peak resident memory of the ik process tree: {peak_mib:.0f} MiB")
        print(f"(input markers in memory as float64: {input_mib:.0f} MiB)")


if __name__ == "__main__":
    main()
