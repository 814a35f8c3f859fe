"""Benchmark the IK engine: frames per second on a 600-frame full-body trial, ~50 markers.

Usage: python scripts/bench_ik.py [--frames 600] [--markers 50] [--workers 2]

The trial is generated from the generic model with hamner2010 markers (a subset of `--markers`
of them), a smooth whole-body motion and 2 mm marker noise, so the figure does not depend on
files outside the repository. Prints frames/s of the solve (compiling the residual happens
once per marker set and is cached; it is reported separately).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from roofing_pipeline.ik.problem import build_ik_problem
from roofing_pipeline.ik.trial import solve_trial
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.markerset_io import load_markerset
from roofing_pipeline.model.scaling import model_marker_positions

SECONDARY = (
    "Toe.Lat",
    "Toe.Med",
    "Midfoot",
    "UA3",
    "medial",
    "MEL",
    "ulna",
    "Temple",
    "Top.Head",
    "Bicep",
    "Rear",
)


def smooth_motion(human, *, frames: int, rate_hz: float, seed: int) -> np.ndarray:
    """(frames, nq) sums of slow sinusoids per joint within the limits; lumbar = thoracic."""
    rng = np.random.default_rng(seed)
    lower, upper = human.joint_limits_rad()
    t = np.arange(frames) / rate_hz
    mid, half = (lower + upper) / 2, (upper - lower) / 2
    freq = rng.uniform(0.2, 0.8, human.n_joints)
    phase = rng.uniform(0, 2 * np.pi, human.n_joints)
    angles = np.clip(
        0.3 * mid + 0.35 * half * np.sin(2 * np.pi * freq * t[:, None] + phase), lower, upper
    )
    names = human.joint_names
    for axis in ("Z", "X"):
        i, j = names.index(f"middle_lumbar_{axis}"), names.index(f"middle_thoracic_{axis}")
        both = np.clip(angles[:, i], max(lower[i], lower[j]), min(upper[i], upper[j]))
        angles[:, i] = angles[:, j] = both
    q = np.tile(human.neutral_q(p_lab_pelvis_m=np.array([0.0, 0.0, 1.0])), (frames, 1))
    q[:, 0] = 0.5 * np.sin(0.3 * t)
    q[:, 7:] = angles
    return q


def make_trial(human, markerset, q: np.ndarray, *, noise_m: float, seed: int, rate_hz: float):
    rng = np.random.default_rng(seed)
    names = markerset.names
    positions = np.stack(
        [np.stack([model_marker_positions(human, markerset, qf)[n] for n in names]) for qf in q]
    )
    positions += rng.normal(scale=noise_m, size=positions.shape)
    return MarkerTrajectories(names, positions, rate_hz=rate_hz)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=600)
    parser.add_argument("--markers", type=int, default=50)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    human = build_human_model()
    full = load_markerset("hamner2010", model=human)
    # Drop secondary markers (extra foot, medial, rear cluster markers) down to --markers,
    # so that every segment keeps enough to be determined.
    secondary = [n for n in full.names if any(s in n for s in SECONDARY)]
    drop = set(secondary[: max(0, len(full.names) - args.markers)])
    markerset = full.subset([n for n in full.names if n not in drop])
    t0 = time.perf_counter()
    problem = build_ik_problem(human, markerset)
    build_s = time.perf_counter() - t0
    q = smooth_motion(human, frames=args.frames, rate_hz=100.0, seed=1)
    trial = make_trial(human, markerset, q, noise_m=0.002, seed=2, rate_hz=100.0)
    best = float("inf")
    for _ in range(args.repeats):
        solution = solve_trial(problem, trial, workers=args.workers)
        best = min(best, solution.solve_seconds)
    result = solution.result
    err = np.rad2deg(np.abs(result.coordinates - q[:, 7:]))
    print(f"markers: {problem.n_markers}, frames: {args.frames}, workers: {args.workers}")
    print(f"problem build (compile or cache): {build_s:.1f} s")
    print(f"solve: {best:.3f} s -> {args.frames / best:.0f} frames/s (best of {args.repeats})")
    print(f"LM iterations per frame: {result.iterations.mean():.2f}")
    print(f"angle error vs truth (2 mm noise): mean {err.mean():.3f} deg, max {err.max():.2f} deg")


if __name__ == "__main__":
    main()
