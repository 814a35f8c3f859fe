"""The IK problem record: NumPy arrays plus the compiled residual, cheap to send to workers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roofing_pipeline.ik.settings import IKSettings

_READ_ONLY = (
    "weights",
    "offsets_in_joint_m",
    "translations_m",
    "drive_scales",
    "regularization",
    "task_weights",
    "task_targets",
    "coupling_sqrt",
    "root_task_weights",
    "root_task_targets",
    "lower",
    "upper",
    "sample_lower",
    "sample_upper",
    "start",
    "rotational",
)


@dataclass(frozen=True)
class IKProblem:
    """A compiled IK problem for one (scaled) model and one ordered list of markers.

    marker_names: markers in residual order; weights: (M,) IK weights from the marker set.
    marker_segments: (M,) segment of each marker; root_marker_mask: (M,) markers on the root.
    marker_joint_ids: (M,) Pinocchio joint each marker is fixed to.
    offsets_in_joint_m: (3, M) marker positions in their parent joint frames.
    translations_m: (3, njoints) joint-origin translations of the model.
    drive_scales: (n_drives,) scale of each joint's coordinate function (1 but for scaled
        OpenSim translation functions).
    regularization: (n,) pull of each free coordinate towards `start` (its default), in cost
        units (w * m^2) per rad^2 or m^2: tiny, it fixes directions no marker determines.
    task_weights, task_targets: (n,) coordinate tasks (OpenSim's IKCoordinateTask); as in
        OpenSim, whose marker goal is normalised by the frame's total marker weight W, a task
        weighs task_weight * W against sum w_i ||error_i||^2 (see `pulls`).
    coupling_sqrt: (n_coupled,) square roots of the coupled pairs' weights.
    root_task_weights, root_task_targets: (6,) coordinate tasks on the six root coordinates.
    lower, upper: (n,) bounds of the free coordinates (rad or m; infinite when unclamped).
    sample_lower, sample_upper: (n,) their ranges, for random restarts.
    start: (n,) the cold-start values (default pose); rotational: (n,) angle (True) or length.
    stages: cold-start stage masks over the markers (M,) each.
    euler_triples: free-coordinate indices of three-rotation joints (see ik.branches).
    residual: compiled (p, R0, x, targets (3, M), sqrt_w (M), offsets, translations,
        drive_scales, sqrt_reg (n + n_coupled), reg_target (n), root_sqrt_w (6),
        root_target (6)) -> [r (3M + n_reg + 6, 1), J (3M + n_reg + 6, 6 + n), model points
        (3, M)] (the pull inputs come from `pulls`); the first 3M rows of r are
        sqrt(w) * (model - measured).
    """

    marker_names: tuple[str, ...]
    weights: np.ndarray
    marker_segments: tuple[str, ...]
    marker_joint_ids: np.ndarray
    root_marker_mask: np.ndarray
    offsets_in_joint_m: np.ndarray
    translations_m: np.ndarray
    drive_scales: np.ndarray
    regularization: np.ndarray
    task_weights: np.ndarray
    task_targets: np.ndarray
    coupling_sqrt: np.ndarray
    root_task_weights: np.ndarray
    root_task_targets: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    sample_lower: np.ndarray
    sample_upper: np.ndarray
    start: np.ndarray
    rotational: np.ndarray
    stages: tuple[np.ndarray, ...]
    euler_triples: tuple[tuple[int, int, int], ...]
    residual: object
    settings: IKSettings

    def __post_init__(self) -> None:
        # Read-only arrays let the compiled function copy them once and reuse them.
        for name in _READ_ONLY:
            getattr(self, name).setflags(write=False)

    def pulls(self, total_marker_weight) -> tuple[np.ndarray, ...]:
        """(sqrt_reg, reg_target, root_sqrt_w, root_target) inputs of the residual for a frame
        whose present markers weigh `total_marker_weight` in all (sum of w_i); given (A, 1)
        totals of A frames, the first three have a row per frame."""
        total = np.asarray(total_marker_weight, dtype=float)
        task = self.task_weights * total
        weight = self.regularization + task
        moment = self.regularization * self.start + task * self.task_targets
        target = np.where(weight > 0, moment / np.where(weight > 0, weight, 1.0), self.start)
        coupling = np.broadcast_to(
            self.coupling_sqrt, (*weight.shape[:-1], self.coupling_sqrt.size)
        )
        sqrt_reg = np.concatenate([np.sqrt(weight), coupling], axis=-1)
        root = np.sqrt(self.root_task_weights * total)
        return sqrt_reg, target, root, self.root_task_targets

    @property
    def n_markers(self) -> int:
        return len(self.marker_names)

    @property
    def n_coordinates(self) -> int:
        """Free coordinates (the IK unknowns after the six of the root)."""
        return self.lower.shape[0]
