"""Small IK trials for the engine's tests, and picklable chunk callbacks that a worker
process runs (spawned workers import this module from the tests folder)."""

from __future__ import annotations

import dataclasses
import os
import warnings

import numpy as np

from roofing_pipeline.errors import SolverError
from roofing_pipeline.ik.problem import build_ik_problem
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.model.build import build_human_model
from roofing_pipeline.model.markerset_io import load_markerset
from roofing_pipeline.model.scaling import model_marker_positions


def small_trial(*, frames: int = 60, chunk_frames: int = 20):
    """(problem, markers): a smooth random motion with 3 mm noise and a gap, hamner2010
    markers on the default model, chunks of chunk_frames."""
    human = build_human_model()
    markerset = load_markerset("hamner2010", model=human)
    problem = build_ik_problem(human, markerset)
    rng = np.random.default_rng(5)
    lower, upper = human.joint_limits_rad()
    q0 = human.neutral_q(p_lab_pelvis_m=np.array([0.2, -0.1, 0.95]))
    q0[7:] = np.clip(rng.uniform(-0.3, 0.3, human.n_joints), lower, upper)
    q1 = q0.copy()
    q1[7:] = np.clip(q0[7:] + rng.uniform(-0.4, 0.4, human.n_joints), lower, upper)
    positions = []
    for t in np.linspace(0.0, 1.0, frames):
        at = model_marker_positions(human, markerset, q0 + (q1 - q0) * t)
        positions.append(np.stack([at[n] for n in problem.marker_names]))
    noise = rng.normal(scale=0.003, size=(frames, problem.n_markers, 3))
    positions = np.array(positions) + noise
    positions[20:26, 5] = np.nan
    markers = MarkerTrajectories(problem.marker_names, positions, rate_hz=100.0)
    settings = dataclasses.replace(problem.settings, chunk_frames=chunk_frames)
    return dataclasses.replace(problem, settings=settings), markers


@dataclasses.dataclass(frozen=True)
class WarnsWhere:
    """then(chunk, result): warns which process solved the chunk; returns that pid."""

    def __call__(self, chunk, result):
        warnings.warn(f"chunk {chunk.start} in process {os.getpid()}", UserWarning, stacklevel=1)
        return os.getpid()


@dataclasses.dataclass(frozen=True)
class FailsInWorker:
    """then(chunk, result) that fails in any process but `home`: raises SolverError
    (how="raise") or ends the process (how="exit")."""

    home: int
    how: str

    def __call__(self, chunk, result):
        if os.getpid() != self.home:
            if self.how == "exit":
                os._exit(3)
            raise SolverError(f"chunk {chunk.start} failed in a worker")
        return None
