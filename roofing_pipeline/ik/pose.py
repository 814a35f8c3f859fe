"""From solved frames to the quantities the dataset needs: coordinates, keypoints, rotations."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from roofing_pipeline.ik.pose_frames import FramePlacements, frame_placements
from roofing_pipeline.ik.track import ChunkResult
from roofing_pipeline.model.human import HumanModel
from roofing_pipeline.rotations import matrix_to_quat_wxyz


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
    """(F, nq) Pinocchio q from a chunk's root poses and free coordinates (as HumanModel.q_of
    per frame; the coordinate functions evaluated for the whole chunk at once)."""
    F = len(chunk.flags)
    q = np.full((F, human.model.nq), np.nan)
    solved = np.flatnonzero(np.isfinite(chunk.p_lab_root_m[:, 0]))
    if not len(solved):
        return q
    cmap = human.coordinate_map
    q[solved, :3] = chunk.p_lab_root_m[solved]
    q[solved, 7:] = cmap.joint_values(cmap.full(chunk.coordinates[solved]))
    q[solved, 3:7] = matrix_to_quat_wxyz(chunk.R_lab_root[solved])[:, [1, 2, 3, 0]]  # xyzw
    return q


def _coordinates(human: HumanModel, p_lab_root_m, R_lab_root, coordinates) -> np.ndarray:
    root = human.root.coordinates(p_lab_root_m, R_lab_root, human.definition.R_model_lab)
    return np.concatenate([root, human.coordinate_map.full(coordinates)], axis=1)


def keypoint_placements(human: HumanModel, *, cache_dir: Path | None = None) -> FramePlacements:
    """The compiled placements pose_outputs needs: the keypoints' joint frames, then their
    parent and child bodies, and per keypoint the pair (parent body, child body). Made once
    per model structure and process; `ik` makes it before its solve starts."""
    kps, K = human.definition.keypoints, len(human.definition.keypoints)
    bodies = sorted({b for kp in kps for b in (kp.parent_body, kp.child_body)} - {"world"})
    frame_ids = [human.joint_frame_id(kp.joint) for kp in kps]
    frame_ids += [human.body_frame_id(b) for b in bodies]
    index = {b: K + i for i, b in enumerate(bodies)} | {"world": -1}
    pairs = tuple((index[kp.parent_body], index[kp.child_body]) for kp in kps)
    return frame_placements(human, tuple(frame_ids), pairs, cache_dir=cache_dir)


def pose_outputs(
    human: HumanModel, chunk: ChunkResult, *, cache_dir: Path | None = None
) -> PoseOutputs:
    """Coordinates, keypoints and keypoint local rotations of a solved chunk.

    cache_dir: where the compiled forward kinematics is kept (default: the IK cache).
    """
    q = q_from_chunk(human, chunk)
    F, K = q.shape[0], len(human.definition.keypoints)
    keypoints = np.full((F, K, 3), np.nan)
    rotations = np.full((F, K, 3, 3), np.nan)
    solved = np.flatnonzero(np.isfinite(q[:, 0]))
    placements = keypoint_placements(human, cache_dir=cache_dir)
    every = len(solved) == F  # most chunks: no copies of their rows
    p, R, x = (a if every else a[solved] for a in (chunk.p_lab_root_m, chunk.R_lab_root,
                                                   chunk.coordinates))  # fmt: skip
    placed = placements.evaluate(p, R, q[:, 7:] if every else q[solved, 7:])
    keypoints[solved] = placed.p_lab_frame_m[:, :K]
    rotations[solved] = placed.R_relative
    coords = np.full((F, len(coordinate_names(human))), np.nan)
    if len(solved):
        coords[solved] = _coordinates(human, p, R, x)
    return PoseOutputs(
        q=q, coordinates=coords, keypoints_lab_m=keypoints, local_rotations=rotations
    )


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
        model_markers_lab_m=np.full((F, 0, 3), np.nan),
        flags=np.zeros(F, dtype=np.uint16),
        iterations=np.zeros(F, dtype=np.int32),
        restarts=np.zeros(F, dtype=np.int32),
    )


def pose_outputs_from_q(human: HumanModel, q: np.ndarray) -> PoseOutputs:
    """Pose outputs of Pinocchio configurations (F, nq) of a URDF model; NaN rows stay NaN."""
    return pose_outputs(human, chunk_from_q(human, q))


def root_angle_columns(human: HumanModel) -> np.ndarray:
    """Columns of PoseOutputs.coordinates holding the root's three angles."""
    return np.flatnonzero(human.root.rotational())


def unwrap_columns(
    coordinates: np.ndarray, columns: np.ndarray, previous: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray | None]:
    """Angles of `columns` made continuous over frames (each within pi of the last finite
    value before it, starting from `previous`, the last row of the chunk before): root
    angles are read off rotation matrices in (-pi, pi], while OpenSim reports them as they
    move (a subject turning round goes past 180 deg). Returns (new array, last finite row)."""
    out = coordinates.copy()
    rows = np.flatnonzero(np.all(np.isfinite(out[:, columns]), axis=1))
    if not len(rows):
        return out, None if previous is None else previous.copy()
    values = out[np.ix_(rows, columns)]
    # Whole turns to take off each row: the row before's plus the nearest whole turns of the
    # step between them, for the chunk at once. Checked against the frame-by-frame rule
    # (they differ only for a step of half a turn, where rounding can go either way).
    turns = np.round(np.diff(values, axis=0) / (2 * np.pi))
    first = (
        np.zeros(len(columns))
        if previous is None
        else np.round((values[0] - previous) / (2 * np.pi))
    )
    turns = np.cumsum(np.vstack([first, turns]), axis=0)
    unwrapped = values - 2 * np.pi * turns
    if not np.array_equal(np.round((values[1:] - unwrapped[:-1]) / (2 * np.pi)), turns[1:]):
        return _unwrap_frame_by_frame(coordinates, columns, previous)
    out[np.ix_(rows, columns)] = unwrapped
    return out, unwrapped[-1].copy()


def _unwrap_frame_by_frame(coordinates, columns, previous):
    """unwrap_columns' rule applied one frame at a time (its reference, and its fallback)."""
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
