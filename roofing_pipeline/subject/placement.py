"""Static pose fit and marker placement (OpenSim's MarkerPlacer) on a scaled model."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from roofing_pipeline.errors import MarkerError
from roofing_pipeline.ik.core import IKProblem
from roofing_pipeline.ik.solver import FramePose
from roofing_pipeline.ik.track import TrialTracker, cold_start
from roofing_pipeline.model.human import HumanModel
from roofing_pipeline.model.markerset import MarkerSet


@dataclass(frozen=True)
class StaticFit:
    """The static pose and its marker errors (m), NaN for markers absent from the trial."""

    pose: FramePose
    marker_names: tuple[str, ...]
    errors_m: np.ndarray

    @property
    def rms_m(self) -> float:
        return float(np.sqrt(np.nanmean(self.errors_m**2)))

    @property
    def max_m(self) -> float:
        return float(np.nanmax(self.errors_m))

    @property
    def worst_marker(self) -> str:
        return self.marker_names[int(np.nanargmax(self.errors_m))]


def targets_in_set_order(problem: IKProblem, labels, positions_m: np.ndarray) -> np.ndarray:
    """(M, 3) measured positions reordered to the problem's markers (NaN where absent)."""
    out = np.full((problem.n_markers, 3), np.nan)
    for k, name in enumerate(problem.marker_names):
        if name in labels:
            out[k] = positions_m[list(labels).index(name)]
    return out


def fit_static_pose(
    problem: IKProblem,
    targets_m: np.ndarray,
    *,
    source: str = "",
    start: FramePose | None = None,
) -> StaticFit:
    """IK of one (time-averaged) frame: the best of a staged cold start (root markers first,
    proximal segments next, limb restarts if needed, as the trial IK's), a plain solve from
    the rigid fit of the root, and, given, a solve from `start` (the pose markers were placed
    on). A static trial is solved once: trying several starts costs little, a wrong branch
    would be baked into every placed marker."""
    present = np.all(np.isfinite(targets_m), axis=1)
    sqrt_w = np.sqrt(problem.weights * present)
    iterations = problem.settings.first_frame_iterations
    tracker = TrialTracker(problem)
    solver = tracker.solver
    candidates = [tracker.cold_solve(targets_m, sqrt_w, present)]
    root = cold_start(problem, targets_m, present)
    if root is not None:
        candidates.append(solver.solve(targets_m, sqrt_w, root, max_iterations=iterations))
    if start is not None:
        candidates.append(solver.solve(targets_m, sqrt_w, start, max_iterations=iterations))
    solutions = [c for c in candidates if c is not None]
    if not solutions:
        raise MarkerError(
            f"{source}: the static trial has fewer than 3 markers on the root segment "
            "(pelvis); cannot fit the static pose"
        )
    solution = min(solutions, key=lambda c: c.cost)
    errors = np.linalg.norm(solution.model_points_m - targets_m, axis=1)
    return StaticFit(solution.pose, problem.marker_names, np.where(present, errors, np.nan))


def place_markers(
    human: HumanModel, markerset: MarkerSet, fit: StaticFit, targets_m: np.ndarray
) -> MarkerSet:
    """Move every non-anatomical marker seen in the static trial onto its measured position."""
    data = human.model.createData()
    pose = fit.pose
    q = human.q_of(pose.p_lab_root_m, pose.R_lab_root, pose.coordinates)
    pin.framesForwardKinematics(human.model, data, q)
    by_name = dict(zip(fit.marker_names, targets_m, strict=True))
    moved = []
    for marker in markerset.markers:
        target = by_name.get(marker.name)
        if marker.anatomical or target is None or not np.all(np.isfinite(target)):
            moved.append(marker)
            continue
        local = data.oMf[human.body_frame_id(marker.body)].actInv(target)
        moved.append(dataclasses.replace(marker, offset_m=tuple(float(v) for v in local)))
    return markerset.with_markers(tuple(moved))
