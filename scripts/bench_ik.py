"""Benchmark the IK engine: frames per second on a 600-frame full-body trial, ~50 markers.

Usage: python scripts/bench_ik.py [--frames 600] [--markers 50] [--workers 2]
    [--model human36|pose2sim|DIR] [--markerset hamner2010]

The trial is generated from the generic model with the marker set's markers (a subset of
`--markers` of them), a smooth whole-body motion and 2 mm marker noise, so the figure does not
depend on files outside the repository. Both shipped models carry hamner2010 and plug_in_gait
sets, so `--model` compares them per frame on marker sets of the same size.
Prints frames/s of the solve (compiling the residual happens once per marker set and is
cached; it is reported separately).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from roofing_pipeline.ik.problem import build_ik_problem, undetermined_coordinates
from roofing_pipeline.ik.trial import solve_trial
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.definition import load_model_definition
from roofing_pipeline.model.markerset_io import markerset_for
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


def smooth_motion(human, *, frames: int, rate_hz: float, seed: int):
    """(q (frames, nq), free coordinates (frames, n)): slow sinusoids per rotational free
    coordinate within its range (translational ones at their defaults), coupled pairs equal,
    the root upright and swaying along the lab x axis at 1 m height."""
    rng = np.random.default_rng(seed)
    coords = human.free_coordinates
    lower = np.array([c.range[0] for c in coords])
    upper = np.array([c.range[1] for c in coords])
    t = np.arange(frames) / rate_hz
    mid, half = (lower + upper) / 2, (upper - lower) / 2
    freq = rng.uniform(0.2, 0.8, len(coords))
    phase = rng.uniform(0, 2 * np.pi, len(coords))
    free = np.clip(
        0.3 * mid + 0.35 * half * np.sin(2 * np.pi * freq * t[:, None] + phase), lower, upper
    )
    rotational = np.array([c.rotational for c in coords])
    free[:, ~rotational] = human.free_defaults()[~rotational]
    names = [c.name for c in coords]
    for a, b in human.definition.coupled:
        i, j = names.index(a), names.index(b)
        both = np.clip(free[:, i], max(lower[i], lower[j]), min(upper[i], upper[j]))
        free[:, i] = free[:, j] = both
    R_lab_root = human.definition.R_model_lab.T
    q = np.stack(
        [human.q_of(np.array([0.5 * np.sin(0.3 * tf), 0.0, 1.0]), R_lab_root, f)
         for tf, f in zip(t, free, strict=True)]
    )  # fmt: skip
    return q, free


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
    parser.add_argument("--model", default="human36", help="a shipped model or a model folder")
    parser.add_argument("--markerset", default="hamner2010")
    args = parser.parse_args()
    human = build_human_model(load_model_definition(args.model))
    full = markerset_for(args.markerset, human)
    # Drop secondary markers (extra foot, medial, rear cluster markers) down to --markers,
    # so that every segment keeps enough to be determined.
    secondary = [n for n in full.names if any(s in n for s in SECONDARY)]
    drop = set(secondary[: max(0, len(full.names) - args.markers)])
    markerset = full.subset([n for n in full.names if n not in drop])
    t0 = time.perf_counter()
    problem = build_ik_problem(human, markerset)
    build_s = time.perf_counter() - t0
    q, free = smooth_motion(human, frames=args.frames, rate_hz=100.0, seed=1)
    trial = make_trial(human, markerset, q, noise_m=0.002, seed=2, rate_hz=100.0)
    best = float("inf")
    for _ in range(args.repeats):
        solution = solve_trial(problem, trial, workers=args.workers)
        best = min(best, solution.solve_seconds)
    result = solution.result
    names = tuple(c.name for c in human.free_coordinates)
    unmeasured = set(undetermined_coordinates(problem, names))
    # Coordinates no marker moves stay at the regularisation's target: not scored.
    scored = np.array([c.rotational and c.name not in unmeasured for c in human.free_coordinates])
    err = np.rad2deg(np.abs(result.coordinates - free)[:, scored])
    print(f"model: {human.definition.name}, marker set: {markerset.name}")
    print(f"markers: {problem.n_markers}, frames: {args.frames}, workers: {args.workers}")
    print(f"problem build (compile or cache): {build_s:.1f} s")
    print(f"solve: {best:.3f} s -> {args.frames / best:.0f} frames/s (best of {args.repeats})")
    print(f"LM iterations per frame: {result.iterations.mean():.2f}")
    print(
        f"angle error vs truth (2 mm noise, {scored.sum()} coordinates; not scored, no marker "
        f"moves them: {', '.join(sorted(unmeasured)) or 'none'}): mean {err.mean():.3f} deg, "
        f"max {err.max():.2f} deg"
    )


if __name__ == "__main__":
    main()
