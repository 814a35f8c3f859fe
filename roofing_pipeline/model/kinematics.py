"""Forward kinematics of a Pinocchio joint tree as CasADi expressions.

The PyPI `pin` wheel ships no `pinocchio.casadi`, so the tree is rebuilt here from the model's
parents, joint placements and joint axes. The root is a free flyer given by its lab position
p_lab_root (m) and rotation R_lab_root; every other joint has one degree of freedom, revolute
(value in rad) or prismatic (m), and takes one value expression each, in Pinocchio's q order.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from roofing_pipeline.errors import ModelError

_AXES = {
    "JointModelRX": (1.0, 0.0, 0.0),
    "JointModelRY": (0.0, 1.0, 0.0),
    "JointModelRZ": (0.0, 0.0, 1.0),
    "JointModelPX": (1.0, 0.0, 0.0),
    "JointModelPY": (0.0, 1.0, 0.0),
    "JointModelPZ": (0.0, 0.0, 1.0),
}
_PRISMATIC = ("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")


@dataclass(frozen=True)
class PointOnBody:
    """A point fixed to a body: the body's parent joint and the point in that joint's frame (m)."""

    joint_id: int
    offset_in_joint_m: np.ndarray


def joint_axis(model: pin.Model, joint_id: int) -> np.ndarray:
    """Unit axis of a 1-DoF joint (rotation or translation), in the joint frame."""
    joint = model.joints[joint_id]
    name = joint.shortname()
    if name in _AXES:
        return np.array(_AXES[name])
    if name in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
        return np.asarray(joint.extract().axis, dtype=float)
    raise ModelError(f"joint {model.names[joint_id]!r}: type {name} is not supported")


def is_prismatic(model: pin.Model, joint_id: int) -> bool:
    """True for a translation joint, False for a rotation."""
    return model.joints[joint_id].shortname() in _PRISMATIC


def point_on_body(model: pin.Model, frame_id: int, offset_body_m: np.ndarray) -> PointOnBody:
    """Express a point given in a body frame in the frame of the body's parent joint."""
    frame = model.frames[frame_id]
    offset = (
        frame.placement.rotation @ np.asarray(offset_body_m, float) + frame.placement.translation
    )
    return PointOnBody(joint_id=int(frame.parentJoint), offset_in_joint_m=offset)


def _rotation_about(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    c, s = ca.cos(angle), ca.sin(angle)
    if np.count_nonzero(axis) == 1:
        k = int(np.flatnonzero(axis)[0])
        s = s * float(np.sign(axis[k]))
        if k == 0:
            return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))
        if k == 1:
            return ca.vertcat(ca.horzcat(c, 0, s), ca.horzcat(0, 1, 0), ca.horzcat(-s, 0, c))
        return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
    K = ca.DM([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return ca.DM.eye(3) + s * K + (1 - c) * (K @ K)


def joint_placements_sx(
    model: pin.Model,
    p_lab_root: ca.SX,
    R_lab_root: ca.SX,
    values,
    translations: ca.SX | None = None,
) -> list[tuple[ca.SX, ca.SX]]:
    """(R_lab_joint, p_lab_joint) of every joint as CasADi expressions, indexed by joint id.

    values: the joint values (rad or m) in q order (joint ids 2..njoints-1): an SX vector or
        a list of SX scalars.
    translations: optional (3, njoints) symbolic joint-origin translations in the parent joint
        frame (m), replacing the model's, so one expression serves every scaled copy of a model.
    """
    if model.joints[1].shortname() != "JointModelFreeFlyer":
        raise ModelError("the model's first joint must be a free flyer")
    placements: list[tuple[ca.SX, ca.SX]] = [(ca.SX.eye(3), ca.SX.zeros(3, 1))] * model.njoints
    placements[1] = (R_lab_root, p_lab_root)
    for j in range(2, model.njoints):
        parent = model.parents[j]
        R_parent, p_parent = placements[parent]
        M = model.jointPlacements[j]
        R_fixed = R_parent @ ca.DM(M.rotation)
        offset = ca.DM(M.translation) if translations is None else translations[:, j]
        p_joint = p_parent + R_parent @ offset
        value = values[model.joints[j].idx_q - 7]
        axis = joint_axis(model, j)
        if is_prismatic(model, j):
            placements[j] = (R_fixed, p_joint + R_fixed @ (ca.DM(axis) * value))
        else:
            placements[j] = (R_fixed @ _rotation_about(axis, value), p_joint)
    return placements


def points_sx(
    placements: list[tuple[ca.SX, ca.SX]], joint_ids: list[int], offsets_in_joint: ca.SX | ca.DM
) -> ca.SX:
    """(3, n) lab positions of points fixed to joints, at `offsets_in_joint` (3, n) in metres."""
    cols = [
        placements[j][1] + placements[j][0] @ offsets_in_joint[:, k]
        for k, j in enumerate(joint_ids)
    ]
    return ca.horzcat(*cols)


def joint_translations(model: pin.Model) -> np.ndarray:
    """(3, njoints) joint-origin translations in their parent joint frames (m)."""
    return np.stack([model.jointPlacements[j].translation for j in range(model.njoints)], axis=1)


def skew_sx(v: ca.SX) -> ca.SX:
    return ca.vertcat(
        ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0)
    )
