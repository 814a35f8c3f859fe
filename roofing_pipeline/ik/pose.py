"""From solved frames to the quantities the dataset needs: coordinates, keypoints, rotations."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from roofing_pipeline.ik.track import ChunkResult
from roofing_pipeline.model.human import HumanModel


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


def coordinate_names(human: HumanModel) -> tuple[str, ...]:
    """Names of the columns of PoseOutputs.coordinates."""
    return human.root.names + tuple(c.name for c in human.coordinates)


def coordinate_rotational(human: HumanModel) -> np.ndarray:
    """Per column of PoseOutputs.coordinates: True for an angle (rad), False for metres."""
    return np.array(human.root.rotational() + tuple(c.rotational for c in human.coordinates))


def q_from_chunk(human: HumanModel, chunk: ChunkResult) -> np.ndarray:
    """(F, nq) Pinocchio q from a chunk's root poses and free coordinates."""
    F = len(chunk.flags)
    q = np.full((F, human.model.nq), np.nan)
    for f in range(F):
        if np.isfinite(chunk.p_lab_root_m[f, 0]):
            q[f] = human.q_of(chunk.p_lab_root_m[f], chunk.R_lab_root[f], chunk.coordinates[f])
    return q


def _body_rotation(human: HumanModel, data: pin.Data, body: str) -> np.ndarray:
    if body == "world":
        return human.definition.R_model_lab.T  # the model world seen from the lab
    return data.oMf[human.body_frame_id(body)].rotation


def _coordinates(human: HumanModel, chunk: ChunkResult) -> np.ndarray:
    R_model_lab = human.definition.R_model_lab
    root = human.root.coordinates(chunk.p_lab_root_m, chunk.R_lab_root, R_model_lab)
    rest = human.coordinate_map.full(chunk.coordinates)
    return np.concatenate([root, rest], axis=1)


def pose_outputs(human: HumanModel, chunk: ChunkResult) -> PoseOutputs:
    """Coordinates, keypoints and keypoint local rotations of a solved chunk."""
    q = q_from_chunk(human, chunk)
    F, K = q.shape[0], len(human.definition.keypoints)
    keypoints = np.full((F, K, 3), np.nan)
    rotations = np.full((F, K, 3, 3), np.nan)
    model, data = human.model, human.model.createData()
    frame_ids = [human.joint_frame_id(kp.joint) for kp in human.definition.keypoints]
    for f in range(F):
        if not np.isfinite(q[f, 0]):
            continue
        pin.framesForwardKinematics(model, data, q[f])
        for k, kp in enumerate(human.definition.keypoints):
            keypoints[f, k] = data.oMf[frame_ids[k]].translation
            R_parent = _body_rotation(human, data, kp.parent_body)
            rotations[f, k] = R_parent.T @ _body_rotation(human, data, kp.child_body)
    solved = np.isfinite(q[:, 0])
    coords = np.full((F, len(coordinate_names(human))), np.nan)
    if solved.any():
        coords[solved] = _coordinates(human, _rows(chunk, solved))
    return PoseOutputs(
        q=q, coordinates=coords, keypoints_lab_m=keypoints, local_rotations=rotations
    )


def _rows(chunk: ChunkResult, mask: np.ndarray) -> ChunkResult:
    return ChunkResult(**{k: getattr(chunk, k)[mask] for k in ChunkResult.__dataclass_fields__})


def chunk_from_q(human: HumanModel, q: np.ndarray) -> ChunkResult:
    """A ChunkResult holding Pinocchio configurations of a model whose joints are its free
    coordinates (URDF models), for outputs of poses that were not solved (synthetic truth)."""
    if not human.coordinate_map.identity:
        raise ValueError("chunk_from_q needs a model whose joints are its coordinates")
    F = q.shape[0]
    R = np.full((F, 3, 3), np.nan)
    for f in range(F):
        if np.isfinite(q[f, 0]):
            R[f] = pin.Quaternion(q[f, 3:7]).normalized().toRotationMatrix()
    return ChunkResult(
        p_lab_root_m=q[:, :3],
        R_lab_root=R,
        coordinates=q[:, 7:],
        marker_errors_m=np.full((F, 0), np.nan),
        flags=np.zeros(F, dtype=np.uint16),
        iterations=np.zeros(F, dtype=np.int32),
    )


def pose_outputs_from_q(human: HumanModel, q: np.ndarray) -> PoseOutputs:
    """Pose outputs of Pinocchio configurations (F, nq) of a URDF model; NaN rows stay NaN."""
    return pose_outputs(human, chunk_from_q(human, q))


def root_angle_columns(human: HumanModel) -> np.ndarray:
    """Columns of PoseOutputs.coordinates holding the root's three angles."""
    return np.array([k for k, (kind, _) in enumerate(human.root.order) if kind == "r"])


def unwrap_columns(
    coordinates: np.ndarray, columns: np.ndarray, previous: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Angles of `columns` made continuous over frames (each within pi of the last finite
    value before it, starting from `previous`, the last row of the chunk before): root
    angles are read off rotation matrices in (-pi, pi], while OpenSim reports them as they
    move (a subject turning round goes past 180 deg). Returns (new array, last finite row)."""
    out = coordinates.copy()
    last = None if previous is None else previous.copy()
    for f in range(out.shape[0]):
        row = out[f, columns]
        if not np.all(np.isfinite(row)):
            continue
        if last is not None:
            row = row - 2 * np.pi * np.round((row - last) / (2 * np.pi))
            out[f, columns] = row
        last = row
    return out, last


def compute_pose_outputs(human: HumanModel, chunk: ChunkResult) -> PoseOutputs:
    """Pose outputs of a solved chunk (see pose_outputs)."""
    return pose_outputs(human, chunk)
