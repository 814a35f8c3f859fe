"""The six root coordinates: how they follow from the free-flyer root pose, and back.

The IK moves the root as a free flyer (position and a rotation matrix, no Euler singularity);
the coordinates written to ik.h5 and ik.mot are derived from it per frame:
- URDF models ("lab_zxy"): pelvis_tx/ty/tz are the root position in the lab (m) and
  pelvis_rz/rx/ry the intrinsic ZXY angles (rad) of the root in the model world (Y up).
- imported OpenSim models ("osim"): the root joint's own coordinates. Its child frame M is the
  free flyer; with F its parent frame in ground (the model world),
  R_F_M = R(a1, q1) R(a2, q2) R(a3, q3) (body-fixed, axes a_i in F) and p_F_M = sum t_j b_j,
  as OpenSim's CustomJoint and FreeJoint define them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from roofing_pipeline.errors import ModelError
from roofing_pipeline.rotations import axis_rotation

LAB_ZXY_NAMES = ("pelvis_tx", "pelvis_ty", "pelvis_tz", "pelvis_rz", "pelvis_rx", "pelvis_ry")


def _xyz_intrinsic(R: np.ndarray) -> np.ndarray:
    """(..., 3) angles (a, b, c) with R = Rx(a) Ry(b) Rz(c); b in [-pi/2, pi/2]."""
    b = np.arcsin(np.clip(R[..., 0, 2], -1.0, 1.0))
    a = np.arctan2(-R[..., 1, 2], R[..., 2, 2])
    c = np.arctan2(-R[..., 0, 1], R[..., 0, 0])
    return np.stack([a, b, c], axis=-1)


def _zxy_intrinsic(R: np.ndarray) -> np.ndarray:
    """(..., 3) angles (z, x, y) with R = Rz(z) Rx(x) Ry(y); x in [-pi/2, pi/2]."""
    x = np.arcsin(np.clip(R[..., 2, 1], -1.0, 1.0))
    z = np.arctan2(-R[..., 0, 1], R[..., 1, 1])
    y = np.arctan2(-R[..., 2, 0], R[..., 2, 2])
    return np.stack([z, x, y], axis=-1)


@dataclass(frozen=True)
class RootJoint:
    """The model's six root coordinates (see module docstring).

    names: the six names in output order (for "osim", the order of the model file).
    rotation_axes, translation_axes: (3, 3), one unit axis per row, orthonormal ("osim").
    R_ground_F, p_ground_F: the root joint's parent frame in ground ("osim").
    order: for "osim", where each of names lies: ("r", i) rotation i or ("t", j) translation j.
    defaults: (6,) default values in names order (OpenSim's default_value; 0 for URDF models).
    """

    kind: str
    names: tuple[str, ...]
    rotation_axes: np.ndarray
    translation_axes: np.ndarray
    R_ground_F: np.ndarray
    p_ground_F: np.ndarray
    order: tuple[tuple[str, int], ...]
    defaults: np.ndarray

    def key(self) -> tuple:
        """What code generated from coordinates_sx depends on (its constants)."""
        arrays = (self.rotation_axes, self.translation_axes, self.R_ground_F, self.p_ground_F)
        return (self.kind, self.order, *(np.asarray(a, float).tobytes() for a in arrays))

    def rotational(self) -> tuple[bool, ...]:
        """Per name: True for an angle (rad), False for a translation (m)."""
        return tuple(kind == "r" for kind, _ in self.order)

    def coordinates(
        self, p_lab_M: np.ndarray, R_lab_M: np.ndarray, R_model_lab: np.ndarray
    ) -> np.ndarray:
        """(..., 6) root coordinates in `names` order from the root pose (lab, m)."""
        R_model_M = R_model_lab @ R_lab_M
        if self.kind == "lab_zxy":
            return np.concatenate([p_lab_M, _zxy_intrinsic(R_model_M)], axis=-1)
        R_F_M = self.R_ground_F.T @ R_model_M
        p_F = (np.einsum("ij,...j->...i", R_model_lab, p_lab_M) - self.p_ground_F) @ self.R_ground_F
        B = self.rotation_axes.T.copy()
        flip = np.linalg.det(B) < 0  # a left-handed axis triple: turn the third axis around
        if flip:
            B[:, 2] *= -1.0
        angles = _xyz_intrinsic(B.T @ R_F_M @ B)
        if flip:
            angles[..., 2] *= -1.0
        shifts = p_F @ self.translation_axes.T
        return np.stack(
            [angles[..., i] if kind == "r" else shifts[..., i] for kind, i in self.order], axis=-1
        )

    def coordinates_sx(self, p_lab_M, R_lab_M, R_model_lab: np.ndarray) -> list:
        """The six root coordinates (names order) as CasADi expressions of one root pose."""
        import casadi as ca

        Rm = ca.DM(R_model_lab) @ R_lab_M
        if self.kind == "lab_zxy":
            z, y = ca.atan2(-Rm[0, 1], Rm[1, 1]), ca.atan2(-Rm[2, 0], Rm[2, 2])
            values = {("t", i): p_lab_M[i] for i in range(3)}
            values.update({("r", 0): z, ("r", 1): ca.asin(Rm[2, 1]), ("r", 2): y})
            return [values[key] for key in self.order]
        R_F_M = ca.DM(self.R_ground_F.T) @ Rm
        p_F = ca.DM(self.R_ground_F.T) @ (ca.DM(R_model_lab) @ p_lab_M - ca.DM(self.p_ground_F))
        B = self.rotation_axes.T.copy()
        flip = np.linalg.det(B) < 0
        if flip:
            B[:, 2] *= -1.0
        Rp = ca.DM(B.T) @ R_F_M @ ca.DM(B)
        a, b = ca.atan2(-Rp[1, 2], Rp[2, 2]), ca.asin(Rp[0, 2])
        c = ca.atan2(-Rp[0, 1], Rp[0, 0])
        angles = (a, b, -c if flip else c)
        shifts = ca.DM(self.translation_axes) @ p_F
        return [angles[i] if kind == "r" else shifts[i] for kind, i in self.order]

    def pose(self, values: np.ndarray, R_model_lab: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(p_lab_M (..., 3), R_lab_M (..., 3, 3)) from (..., 6) root coordinates."""
        values = np.asarray(values, dtype=float)
        rot = {i: values[..., k] for k, (kind, i) in enumerate(self.order) if kind == "r"}
        shift = {i: values[..., k] for k, (kind, i) in enumerate(self.order) if kind == "t"}
        if self.kind == "lab_zxy":
            R_model_M = (
                axis_rotation(np.array([0.0, 0, 1]), rot[0])
                @ axis_rotation(np.array([1.0, 0, 0]), rot[1])
                @ axis_rotation(np.array([0.0, 1, 0]), rot[2])
            )
            p_lab = np.stack([shift[0], shift[1], shift[2]], axis=-1)
            return p_lab, R_model_lab.T @ R_model_M
        R_F_M = np.broadcast_to(np.eye(3), (*values.shape[:-1], 3, 3))
        for i in range(3):
            R_F_M = R_F_M @ axis_rotation(self.rotation_axes[i], rot[i])
        p_F = sum(shift[j][..., None] * self.translation_axes[j] for j in range(3))
        p_model = self.p_ground_F + p_F @ self.R_ground_F.T
        R_model_M = self.R_ground_F @ R_F_M
        return p_model @ R_model_lab, R_model_lab.T @ R_model_M


def lab_zxy_root() -> RootJoint:
    """The root of URDF models: lab position and model-world ZXY angles."""
    order = (("t", 0), ("t", 1), ("t", 2), ("r", 0), ("r", 1), ("r", 2))
    eye = np.eye(3)
    return RootJoint("lab_zxy", LAB_ZXY_NAMES, eye, eye, eye, np.zeros(3), order, np.zeros(6))


def osim_root(
    names: tuple[str, ...],
    order: tuple[tuple[str, int], ...],
    rotation_axes: np.ndarray,
    translation_axes: np.ndarray,
    X_ground_F: tuple[np.ndarray, np.ndarray],
    defaults: np.ndarray,
    *,
    where: str,
) -> RootJoint:
    """An OpenSim root joint; ModelError (naming `where`) when its axes are not orthonormal."""
    for label, axes in (("rotation", rotation_axes), ("translation", translation_axes)):
        if not np.allclose(axes @ axes.T, np.eye(3), atol=1e-9):
            raise ModelError(
                f"{where}: the root joint's {label} axes must be orthonormal to be a free root"
            )
    R, p = X_ground_F
    return RootJoint(
        "osim", tuple(names), rotation_axes, translation_axes, R, p, tuple(order), defaults
    )
