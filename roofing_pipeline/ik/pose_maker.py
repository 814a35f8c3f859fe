"""From a solved chunk to its outputs, in any process: no Pinocchio, h5py, SciPy or CasADi.

A chunk's outputs (keypoints, segment rotations, coordinates) are computed by the process
that solved it, a pool worker as well as `ik`'s own, so that `ik` itself only writes them
(ik.trial's `then`). The compiled forward kinematics (ik.pose_frames builds it) and the
model's coordinate functions travel with the problem, pickled once per worker.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from roofing_pipeline.ik.compiled import CompiledFunction
from roofing_pipeline.ik.text import format_lines, marker_error_rows, mot_rows
from roofing_pipeline.ik.track import ChunkResult
from roofing_pipeline.rotations import matrix_to_quat_wxyz, matrix_to_zxy_deg


@dataclass(frozen=True)
class PoseOutputs:
    """Per-frame model outputs (NaN rows where a frame was not solved).

    q: (F, nq) Pinocchio configuration: root position (lab, m), quaternion xyzw, joint values.
    coordinates: (F, 6 + n) the six root coordinates (see model.root: URDF models
        pelvis_tx/ty/tz in the lab (m) and pelvis_rz/rx/ry, intrinsic ZXY in the model world
        (rad); OpenSim models their root joint's coordinates), then every model coordinate
        (rad or m), locked and coupled ones included: see `coordinate_names`.
    keypoints_lab_m: (F, 14, 3) joint centres in the lab frame.
    local_rotations: (F, 14, 3, 3) R_parent_child of each keypoint (see the definition).
    """

    q: np.ndarray
    coordinates: np.ndarray
    keypoints_lab_m: np.ndarray
    local_rotations: np.ndarray


@dataclass(frozen=True)
class Placements:
    """Frames' lab placements for F configurations (FramePlacements.evaluate).

    R_lab_frame: (F, K, 3, 3); p_lab_frame_m: (F, K, 3) m; R_relative: (F, P, 3, 3) the
    rotations R_a^T R_b of the pairs asked for (a = -1: the model world).
    """

    R_lab_frame: np.ndarray
    p_lab_frame_m: np.ndarray
    R_relative: np.ndarray


def frame_constants(human, frame_ids) -> tuple[np.ndarray, ...]:
    """The subject's own numbers that a compiled function of its frames reads (it serves
    every model of the structure): joint translations (3, njoints) m, the frames' positions
    (3, F) m and rotations (9, F, column-major 3 x 3 each) in their joints, and R_lab_world
    (9,) column-major."""
    from roofing_pipeline.model.kinematics import joint_translations

    model = human.model
    local = [model.frames[i].placement for i in frame_ids]
    return (
        joint_translations(model),
        np.stack([m.translation for m in local], axis=1),
        np.stack([m.rotation.T.reshape(-1) for m in local], axis=1),
        human.definition.R_model_lab.reshape(-1),  # R_lab_world column-major: R_model_lab's rows
    )


class FramePlacements:
    """Lab placements of a list of Pinocchio frames of one model, for F configurations.

    Compiled, it holds no Pinocchio object (worker processes evaluate it without importing
    Pinocchio); without a compiler it falls back to NumPy on the model itself.
    """

    def __init__(self, human, frame_ids, pairs, function) -> None:
        model = human.model
        local = [model.frames[i].placement for i in frame_ids]
        R_lab_world = human.definition.R_model_lab.T  # the model world seen from the lab
        self._function, self._K, self._P = function, len(frame_ids), len(pairs)
        self._constants = frame_constants(human, frame_ids)
        parents = [int(model.frames[i].parentJoint) for i in frame_ids]
        self._numpy = None if self.compiled else (model, parents, local, pairs, R_lab_world)

    @property
    def compiled(self) -> bool:
        return isinstance(self._function, CompiledFunction)

    def evaluate(self, p_lab_root_m, R_lab_root, joint_values) -> Placements:
        """The frames' placements and the pairs' rotations.

        p_lab_root_m (F, 3) m, R_lab_root (F, 3, 3): the free flyer's placements;
        joint_values (F, nq - 7): the joint values in q order (rad or m).
        """
        F, K, P = len(p_lab_root_m), self._K, self._P
        if not self.compiled:
            return self._evaluate_numpy(p_lab_root_m, R_lab_root, joint_values)
        if F == 0:
            return Placements(np.zeros((0, K, 3, 3)), np.zeros((0, K, 3)), np.zeros((0, P, 3, 3)))
        self._function.load(None, None, None, *self._constants)
        R_column_major = np.swapaxes(R_lab_root, 1, 2).reshape(F, 9)
        p, R, R_rel = self._function.rows(
            p_lab_root_m, R_column_major, joint_values, None, None, None, None
        )
        # (3, K) and (9, K) column-major per row: K consecutive points and matrices
        return Placements(R.reshape(F, K, 3, 3), p.reshape(F, K, 3), R_rel.reshape(F, P, 3, 3))

    def _evaluate_numpy(self, p_lab_root_m, R_lab_root, joint_values) -> Placements:
        from roofing_pipeline.model.kinematics import joint_placements_batch

        model, parents, local, pairs, R_lab_world = self._numpy
        R, p = joint_placements_batch(model, p_lab_root_m, R_lab_root, joint_values, parents)
        for k, placement in enumerate(local):
            if not placement.isIdentity():  # as Pinocchio's frame placement, to rounding
                p[:, k] = p[:, k] + R[:, k] @ placement.translation
                R[:, k] = R[:, k] @ placement.rotation
        relative = np.zeros((len(p), len(pairs), 3, 3))
        for k, (a, b) in enumerate(pairs):
            R_a = R_lab_world if a < 0 else R[:, a]
            relative[:, k] = np.swapaxes(R_a, -1, -2) @ R[:, b]
        return Placements(R, p, relative)


@dataclass(frozen=True)
class PoseMaker:
    """A chunk's PoseOutputs from its solved root poses and free coordinates.

    placements: the keypoints' joint frames then their bodies, with the (parent, child)
    body rotation of each keypoint (pose.keypoint_placements); coordinate_map, root,
    R_model_lab: the model's (HumanModel); nq: Pinocchio's configuration size.
    """

    placements: FramePlacements
    coordinate_map: object
    root: object
    R_model_lab: np.ndarray
    nq: int
    n_keypoints: int

    @property
    def worker_safe(self) -> bool:
        """Whether it runs without Pinocchio (its forward kinematics compiled)."""
        return self.placements.compiled

    def q(self, chunk: ChunkResult) -> np.ndarray:
        """(F, nq) Pinocchio q (as HumanModel.q_of per frame; the coordinate functions
        evaluated for the whole chunk at once)."""
        F = len(chunk.flags)
        q = np.full((F, self.nq), np.nan)
        solved = np.flatnonzero(np.isfinite(chunk.p_lab_root_m[:, 0]))
        if not len(solved):
            return q
        cmap = self.coordinate_map
        q[solved, :3] = chunk.p_lab_root_m[solved]
        q[solved, 7:] = cmap.joint_values(cmap.full(chunk.coordinates[solved]))
        q[solved, 3:7] = matrix_to_quat_wxyz(chunk.R_lab_root[solved])[:, [1, 2, 3, 0]]  # xyzw
        return q

    def __call__(self, chunk: ChunkResult) -> PoseOutputs:
        q = self.q(chunk)
        F, K = q.shape[0], self.n_keypoints
        keypoints = np.full((F, K, 3), np.nan)
        rotations = np.full((F, K, 3, 3), np.nan)
        solved = np.flatnonzero(np.isfinite(q[:, 0]))
        every = len(solved) == F  # most chunks: no copies of their rows
        p, R, x = (a if every else a[solved] for a in (chunk.p_lab_root_m, chunk.R_lab_root,
                                                       chunk.coordinates))  # fmt: skip
        placed = self.placements.evaluate(p, R, q[:, 7:] if every else q[solved, 7:])
        keypoints[solved] = placed.p_lab_frame_m[:, :K]
        rotations[solved] = placed.R_relative
        root = self.root.coordinates(p, R, self.R_model_lab)
        rest = self.coordinate_map.full(x)
        coords = np.full((F, root.shape[1] + rest.shape[1]), np.nan)
        coords[solved] = np.concatenate([root, rest], axis=1)
        return PoseOutputs(
            q=q, coordinates=coords, keypoints_lab_m=keypoints, local_rotations=rotations
        )


def keypoint_zxy_deg(local_rotations: np.ndarray, *, solved: np.ndarray, hinge: np.ndarray):
    """(F, K, 3) the zxy_deg labels of (F, K, 3, 3) R_parent_child: intrinsic ZXY degrees
    stored (z, x, y), NaN for frames not `solved` (F,), hinges (K,) [flexion, 0, 0].

    z is the rotation about the parent body's lateral axis (+Z, to the subject's right, in
    the Y-up model frames), right-handed: see README "Conventions" for each joint's sign.
    """
    R_safe = np.where(solved[:, None, None, None], local_rotations, np.eye(3))
    zxy = np.where(solved[:, None, None], matrix_to_zxy_deg(R_safe), np.nan)
    zxy[:, np.asarray(hinge, bool), 1:] = 0.0  # hinges store [flexion, 0, 0]
    return zxy


@dataclass(frozen=True)
class DerivedRotations:
    """The keypoints' R_parent_child in ik.h5's other forms (NaN rows where not solved).

    zxy_deg: (F, K, 3) keypoint_zxy_deg; quat_wxyz: (F, K, 4) scalar first, w >= 0
    (the first two matrix columns, ik.h5's rotations/6d, are sliced where written).
    """

    zxy_deg: np.ndarray
    quat_wxyz: np.ndarray


def derived_rotations(pose: PoseOutputs, hinge: np.ndarray) -> DerivedRotations:
    """ik.h5's rotation forms of a chunk's keypoint rotations; hinge: (K,) bool."""
    R = np.asarray(pose.local_rotations, dtype=float)
    solved = np.isfinite(pose.q[:, 0])
    quat = matrix_to_quat_wxyz(np.where(solved[:, None, None, None], R, np.eye(3)))
    return DerivedRotations(
        zxy_deg=keypoint_zxy_deg(R, solved=solved, hinge=hinge),
        quat_wxyz=np.where(solved[:, None, None], quat, np.nan),
    )


def stored_precision(pose: PoseOutputs, rotations: DerivedRotations):
    """The pose and rotations with the arrays ik.h5 stores as float32 made float32 (what
    writing them does anyway): a worker sends half the bytes back. q and coordinates stay
    float64 (stored so, and written to ik.mot)."""
    f4 = np.float32
    pose = replace(pose, keypoints_lab_m=pose.keypoints_lab_m.astype(f4),
                   local_rotations=pose.local_rotations.astype(f4))  # fmt: skip
    return pose, DerivedRotations(rotations.zxy_deg.astype(f4), rotations.quat_wxyz.astype(f4))


@dataclass(frozen=True)
class ChunkOutputs:
    """What `ik` writes of a chunk, made by the process that solved it.

    pose: its PoseOutputs (root angles as read off the matrices: `ik` unwraps them, and
    rewrites the .mot lines of the rows that changes); rotations: their other forms;
    mot_lines, sto_lines: (F,) the chunk's lines of ik.mot and marker_errors.sto.
    uncertainty: its ik.uncertainty_chunk.ChunkUncertainty (None: not asked for).
    """

    pose: PoseOutputs
    rotations: DerivedRotations
    mot_lines: np.ndarray
    sto_lines: np.ndarray
    uncertainty: object = None


@dataclass(frozen=True)
class ChunkOutputMaker:
    """A chunk's ChunkOutputs: `then` of ik.trial.solve_chunks_then (picklable).

    rotational: (C,) True for the coordinates written in degrees; hinge: (K,) bool;
    uncertainty: an ik.uncertainty_chunk.UncertaintyMaker (None: no error bars).
    """

    pose: PoseMaker
    rotational: np.ndarray
    hinge: np.ndarray
    uncertainty: object = None

    def __call__(self, chunk, result: ChunkResult) -> ChunkOutputs:
        """chunk: its ik.trial.ChunkInput."""
        return self.outputs(chunk.time_s, result, chunk)

    def outputs(self, time_s: np.ndarray, result: ChunkResult, chunk=None) -> ChunkOutputs:
        """The outputs of solved frames at times time_s (s); chunk: their solver inputs
        (an ik.chunks.ChunkInput, or None: no uncertainty)."""
        pose = self.pose(result)
        pose, rotations = stored_precision(pose, derived_rotations(pose, self.hinge))
        bars = None
        if self.uncertainty is not None and chunk is not None:
            bars = self.uncertainty(result, chunk.sqrt_w, chunk.filled, start=chunk.start)
        return ChunkOutputs(
            pose=pose,
            rotations=rotations,
            mot_lines=format_lines(mot_rows(time_s, self.rotational, pose.coordinates)),
            sto_lines=format_lines(marker_error_rows(time_s, result.marker_errors_m)),
            uncertainty=bars,
        )
