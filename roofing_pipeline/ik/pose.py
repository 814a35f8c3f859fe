"""From solved frames to the quantities the dataset needs: coordinates, keypoints, rotations."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from roofing_pipeline.ik.pose_frames import frame_placements
from roofing_pipeline.ik.pose_maker import FramePlacements, PoseMaker, PoseOutputs
from roofing_pipeline.ik.track import ChunkResult
from roofing_pipeline.model.human import HumanModel


def coordinate_names(human: HumanModel) -> tuple[str, ...]:
    """Names of the columns of PoseOutputs.coordinates."""
    return human.root.names + tuple(c.name for c in human.coordinates)


def coordinate_rotational(human: HumanModel) -> np.ndarray:
    """Per column of PoseOutputs.coordinates: True for an angle (rad), False for metres."""
    return np.array(human.root.rotational() + tuple(c.rotational for c in human.coordinates))


def keypoint_frames(human: HumanModel) -> tuple[tuple[int, ...], tuple[tuple[int, int], ...]]:
    """(frame ids, pairs): the keypoints' joint frames, then their parent and child bodies;
    per keypoint the pair (parent body, child body) as indices into the frames (-1: the
    model world)."""
    kps, K = human.definition.keypoints, len(human.definition.keypoints)
    bodies = sorted({b for kp in kps for b in (kp.parent_body, kp.child_body)} - {"world"})
    frame_ids = [human.joint_frame_id(kp.joint) for kp in kps]
    frame_ids += [human.body_frame_id(b) for b in bodies]
    index = {b: K + i for i, b in enumerate(bodies)} | {"world": -1}
    pairs = tuple((index[kp.parent_body], index[kp.child_body]) for kp in kps)
    return tuple(frame_ids), pairs


def keypoint_placements(human: HumanModel, *, cache_dir: Path | None = None) -> FramePlacements:
    """The compiled placements pose_outputs needs (keypoint_frames). Made once per model
    structure and process; `ik` makes it before its solve starts."""
    frame_ids, pairs = keypoint_frames(human)
    return frame_placements(human, frame_ids, pairs, cache_dir=cache_dir)


def pose_maker(human: HumanModel, *, cache_dir: Path | None = None) -> PoseMaker:
    """What makes a chunk's PoseOutputs for `human`, picklable; without Pinocchio when its
    forward kinematics is compiled (`worker_safe`)."""
    return PoseMaker(
        placements=keypoint_placements(human, cache_dir=cache_dir),
        coordinate_map=human.coordinate_map,
        root=human.root,
        R_model_lab=human.definition.R_model_lab,
        nq=human.model.nq,
        n_keypoints=len(human.definition.keypoints),
    )


def pose_outputs(
    human: HumanModel, chunk: ChunkResult, *, cache_dir: Path | None = None
) -> PoseOutputs:
    """Coordinates, keypoints and keypoint local rotations of a solved chunk.

    cache_dir: where the compiled forward kinematics is kept (default: the IK cache).
    """
    return pose_maker(human, cache_dir=cache_dir)(chunk)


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
