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
from roofing_pipeline.rotations import axis_rotation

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


def chain_joints(model: pin.Model, joint_id: int) -> list[int]:
    """1-DoF joints from the root's child down to `joint_id` (the free flyer excluded)."""
    chain = []
    while joint_id > 1:
        chain.append(joint_id)
        joint_id = model.parents[joint_id]
    return chain[::-1]


def root_coordinates_sx(root, p_root, R0, R_model_lab: np.ndarray) -> tuple[ca.SX, ca.SX]:
    """(values (6,), their Jacobian (6, 6) on (p_root, omega)) of a root's six coordinates
    (model.root.Root, names order) at R = R0, omega the root's local rotation increment
    (R = R0 (I + [omega]x), linearised at omega = 0, as the IK's unknowns)."""
    omega = ca.SX.sym("omega", 3)
    R = R0 @ (ca.SX.eye(3) + skew_sx(omega))
    values = ca.vertcat(*root.coordinates_sx(p_root, R, R_model_lab))
    J = ca.jacobian(values, ca.vertcat(p_root, omega))
    zero = ca.SX.zeros(3)
    return ca.substitute(values, omega, zero), ca.substitute(J, omega, zero)


def point_jacobian_sx(model, placements, R0, p_root, point, joint_id, dvalues, n: int) -> ca.SX:
    """(3, 6 + n) geometric Jacobian of a point fixed to `joint_id`.

    Columns: root translation (identity), root local rotation increment omega (with
    R = R0 (I + [omega]x): d/d omega = -R0 [R0^T (point - p_root)]x), then the free
    coordinates: sum over the chain's joints of (axis x lever, or axis) * d value / d x.
    placements: joint_placements_sx's; dvalues: per joint value (q order), its (1, n)
    derivative in the free coordinates.
    """
    J = ca.SX.zeros(3, 6 + n)
    J[:, 0:3] = ca.SX.eye(3)
    J[:, 3:6] = -R0 @ skew_sx(R0.T @ (point - p_root))
    for j in chain_joints(model, joint_id):
        axis = _lab_axis(model, placements, j)
        column = axis if is_prismatic(model, j) else ca.cross(axis, point - placements[j][1])
        J[:, 6:] += column @ dvalues[j - 2]
    return J


def turn_jacobian_sx(model, placements, plus, minus, dvalues, n: int) -> ca.SX:
    """(3, n) d theta / dx (lab frame) of the turn of the joints `plus` less the joints
    `minus` (their revolute axes, times d value / d x; prismatic joints do not turn)."""
    J = ca.SX(3, n)  # structurally zero: the joints' columns only
    for sign, joints in ((1.0, plus), (-1.0, minus)):
        for j in joints:
            if not is_prismatic(model, j):
                J += sign * _lab_axis(model, placements, j) @ dvalues[j - 2]
    return J


def _lab_axis(model, placements, joint_id: int) -> ca.SX:
    """(3,) a 1-DoF joint's axis in the lab (placements: joint_placements_sx's)."""
    return placements[joint_id][0] @ ca.DM(joint_axis(model, joint_id))


def joint_placements_batch(
    model: pin.Model,
    p_lab_root_m: np.ndarray,
    R_lab_root: np.ndarray,
    values: np.ndarray,
    joint_ids: list[int],
) -> tuple[np.ndarray, np.ndarray]:
    """Lab placements of joints for F configurations at once, as Pinocchio's
    forwardKinematics gives them one by one (oMi), to rounding.

    p_lab_root_m (F, 3) m and R_lab_root (F, 3, 3): the free flyer's placement; values
    (F, nq - 7): the joint values (rad or m) in q order; joint_ids: the joints wanted.
    Returns R_lab_joint (F, J, 3, 3) and p_lab_joint_m (F, J, 3) in joint_ids' order.
    """
    if model.joints[1].shortname() != "JointModelFreeFlyer":
        raise ModelError("the model's first joint must be a free flyer")
    F = len(p_lab_root_m)
    R = {0: np.broadcast_to(np.eye(3), (F, 3, 3)), 1: R_lab_root}
    p = {0: np.zeros((F, 3)), 1: p_lab_root_m}
    for j in sorted(_with_ancestors(model, joint_ids) - {0, 1}):  # parents before children
        parent, M = model.parents[j], model.jointPlacements[j]
        R_parent = R[parent]
        # (F, 3, 3) @ (3, 3) as one (3F, 3) @ (3, 3) product
        R_fixed = (R_parent.reshape(-1, 3) @ M.rotation).reshape(F, 3, 3)
        p[j] = p[parent] + R_parent @ M.translation
        value, axis = values[:, model.joints[j].idx_q - 7], joint_axis(model, j)
        if is_prismatic(model, j):
            R[j] = R_fixed
            p[j] = p[j] + (R_fixed @ axis) * value[:, None]
        else:
            R[j] = _times_rotation_about(R_fixed, axis, value)
    return np.stack([R[j] for j in joint_ids], axis=1), np.stack([p[j] for j in joint_ids], 1)


def _with_ancestors(model: pin.Model, joint_ids: list[int]) -> set[int]:
    found: set[int] = set()
    for j in joint_ids:
        while j not in found:
            found.add(j)
            j = model.parents[j] if j else 0
    return found


def _times_rotation_about(R: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """R (F, 3, 3) @ the rotations by angle (F,) rad about a unit axis (3,) (_rotation_about)."""
    if np.count_nonzero(axis) == 1:  # about a frame axis: two columns mix
        c, s = np.cos(angle), np.sin(angle)
        k = int(np.flatnonzero(axis)[0])
        s = s * float(np.sign(axis[k]))
        i, j = (k + 1) % 3, (k + 2) % 3
        out = R.copy()
        out[:, :, i] = R[:, :, i] * c[:, None] + R[:, :, j] * s[:, None]
        out[:, :, j] = R[:, :, j] * c[:, None] - R[:, :, i] * s[:, None]
        return out
    return R @ axis_rotation(axis, angle)
