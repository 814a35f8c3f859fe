"""The human model record: a Pinocchio tree on a free-flyer root, its coordinates and definition."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from roofing_pipeline.errors import ModelError
from roofing_pipeline.model.coordinates import Coordinate, CoordinateMap, Drive
from roofing_pipeline.model.definition import ModelDefinition
from roofing_pipeline.model.root import RootJoint

ROOT_JOINT = "root_joint"


@dataclass(frozen=True)
class HumanModel:
    """A loaded (generic or scaled) human model.

    model: Pinocchio model, free-flyer root; q = [p_lab_root (3, m), quat_xyzw (4), then one
        value per 1-DoF joint (rad, or m for prismatic joints)]. Treat it as read-only: every
        function that changes it builds a new one.
    definition: segments, keypoints and the lab-to-model rotation.
    source_path: the URDF or .osim file it was built from.
    coordinates: the model's coordinates after the six of the root (URDF: one per joint).
    drives: per Pinocchio joint 2..njoints-1, the coordinate and function it follows.
    root: how the six root coordinates follow from the free-flyer pose.
    """

    model: pin.Model
    definition: ModelDefinition
    source_path: Path
    coordinates: tuple[Coordinate, ...]
    drives: tuple[Drive, ...]
    root: RootJoint

    @property
    def urdf_path(self) -> Path:
        """The URDF of a URDF model (ModelError for an imported OpenSim model)."""
        if self.definition.kind != "urdf":
            raise ModelError(f"model {self.definition.name} is not a URDF model")
        return self.source_path

    @functools.cached_property
    def coordinate_map(self) -> CoordinateMap:
        return CoordinateMap(self.coordinates, self.drives)

    @property
    def free_coordinates(self) -> tuple[Coordinate, ...]:
        """The IK unknowns after the root: coordinates neither locked nor coupled."""
        return tuple(self.coordinates[i] for i in self.coordinate_map.free_indices)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The 1-DoF Pinocchio joints in q order (after the 7 root coordinates)."""
        return tuple(self.model.names[j] for j in range(2, self.model.njoints))

    @property
    def n_joints(self) -> int:
        return self.model.njoints - 2

    def body_frame_id(self, body: str) -> int:
        """Pinocchio frame id of a body (URDF link, OpenSim body); ModelError naming it."""
        if not self.model.existBodyName(body):
            raise ModelError(f"model {self.definition.name} has no body {body!r}")
        return self.model.getBodyId(body)

    def joint_id(self, joint: str) -> int:
        if not self.model.existJointName(joint):
            raise ModelError(f"model {self.definition.name} has no joint {joint!r}")
        return self.model.getJointId(joint)

    def joint_frame_id(self, joint: str) -> int:
        """Frame of a joint centre: a URDF joint's frame, or an OpenSim joint's child frame."""
        for kind in (pin.FrameType.JOINT, pin.FrameType.OP_FRAME):
            if self.model.existFrame(joint, kind):
                return self.model.getFrameId(joint, kind)
        raise ModelError(f"model {self.definition.name} has no joint {joint!r}")

    def joint_limits_rad(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper limits of the revolute joints (rad), from the URDF (URDF models)."""
        return (self.model.lowerPositionLimit[7:].copy(), self.model.upperPositionLimit[7:].copy())

    def ik_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of the free coordinates: their range when clamped, else unbounded."""
        free = self.free_coordinates
        lower = np.array([c.range[0] if c.clamped else -np.inf for c in free])
        upper = np.array([c.range[1] if c.clamped else np.inf for c in free])
        return lower, upper

    def free_defaults(self) -> np.ndarray:
        """Default values of the free coordinates (the standing pose)."""
        return np.array([c.default for c in self.free_coordinates])

    def q_of(self, p_lab_root_m, R_lab_root, free_values) -> np.ndarray:
        """Pinocchio q of one pose: root position (lab, m), rotation (3, 3), free values."""
        quat = pin.Quaternion(np.asarray(R_lab_root, float)).normalized().coeffs()
        cmap = self.coordinate_map
        joints = cmap.joint_values(cmap.full(np.asarray(free_values, float)))
        return np.concatenate([np.asarray(p_lab_root_m, float), quat, joints])

    def neutral_q(self, *, p_lab_pelvis_m: np.ndarray | None = None) -> np.ndarray:
        """Standing pose: default coordinates, root upright (R_lab_root = R_model_lab^T)."""
        p = np.zeros(3) if p_lab_pelvis_m is None else p_lab_pelvis_m
        return self.q_of(p, self.definition.R_model_lab.T, self.free_defaults())


def check_definition(human: HumanModel) -> None:
    """ModelError when the definition names a body or joint the model lacks."""
    for segment, bodies in human.definition.segments.items():
        for body in bodies:
            if not human.model.existBodyName(body):
                raise ModelError(
                    f"{human.definition.source}: segment {segment} names body {body!r}, "
                    f"which {human.source_path.name} lacks"
                )
    for kp in human.definition.keypoints:
        human.joint_frame_id(kp.joint)
        for body in (kp.parent_body, kp.child_body):
            if body != "world":
                human.body_frame_id(body)
