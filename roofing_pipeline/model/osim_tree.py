"""Build the Pinocchio tree, coordinates and drives of an OpenSim model read by `document`.

Each OpenSim joint becomes a chain of 1-DoF Pinocchio joints, one per transform axis that
moves: prismatic joints first (their axes are in the parent frame F), then revolute joints
(body-fixed, in the joint's order), as OpenSim's SpatialTransform composes them. Constant
axes fold into the fixed placements. Each Pinocchio joint follows one coordinate through its
function (`Drive`), so the walker knee's five joints all follow knee_angle. The root joint
(parent: ground, six coordinates) becomes the free flyer, placed at its child frame M.
Frames added: one BODY frame per body, one OP_FRAME per OpenSim joint at its child frame M
(the joint centre, named after the joint) and one at its parent frame F ("<joint>:parent").
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pinocchio as pin

from roofing_pipeline.errors import ModelError
from roofing_pipeline.model.coordinates import Coordinate, Coupling, Drive
from roofing_pipeline.model.definition import ModelDefinition
from roofing_pipeline.model.human import ROOT_JOINT, HumanModel, check_definition
from roofing_pipeline.model.root import RootJoint, osim_root
from roofing_pipeline.osim.document import JointRecord, OsimDocument, read_osim
from roofing_pipeline.osim.functions import PiecewisePolynomial, linear, split_multiplier
from roofing_pipeline.rotations import axis_rotation

_IDENTITY = linear(1.0, 0.0).key()


def _se3(R: np.ndarray, p: np.ndarray) -> pin.SE3:
    return pin.SE3(np.asarray(R, float), np.asarray(p, float))


def _pure(function) -> bool:
    """A line of slope +-1: OpenSim's test (a LinearFunction) for a pure axis displacement.
    A degree-1 PolynomialFunction of slope +-1 reads alike and passes here, not in OpenSim."""
    if not isinstance(function, PiecewisePolynomial) or function.breakpoints:
        return False
    piece = function.pieces[0]
    return len(piece) == 2 and abs(piece[1]) == 1.0


def _rotational(joint: JointRecord, name: str) -> bool:
    """True when OpenSim 4.6 makes the coordinate Rotational, the only motion type its .mot
    files hold in degrees: the last axis it drives through a slope of +-1 is a rotation. One
    driving axes only through other functions is Coupled, kept as is like a translation.
    OpenSim 4.6 ignores a version 3 file's motion_type (tests/test_osim_fk.py)."""
    rotational = False
    for axis in joint.axes:
        if axis.coordinate == name and _pure(axis.function):
            rotational = axis.rotation
    return rotational


def _tree(doc: OsimDocument) -> tuple[JointRecord, list[JointRecord]]:
    """The root joint and the other joints in parent-before-child order."""
    by_child: dict[str, JointRecord] = {}
    for j in doc.joints:
        if j.child.body in by_child:
            raise ModelError(
                f"{doc.path}: body {j.child.body} is the child of two joints "
                f"({by_child[j.child.body].name}, {j.name}): closed loops are not supported"
            )
        by_child[j.child.body] = j
    root = doc.root_joint()
    for body in doc.bodies:
        if body.name not in by_child:
            raise ModelError(f"{doc.path}: body {body.name} is attached to the model by no joint")
    order, queue = [], deque([root.child.body])
    while queue:
        parent = queue.popleft()
        for j in doc.joints:
            if j.parent.body == parent:
                order.append(j)
                queue.append(j.child.body)
    if len(order) != len(doc.joints) - 1:
        raise ModelError(f"{doc.path}: some joints are not connected to the root body")
    return root, order


def _root_joint(joint: JointRecord, *, where: str) -> RootJoint:
    rot, trans, order = [], [], []
    names = tuple(c.name for c in joint.coordinates)
    for name in names:
        axes = [a for a in joint.axes if a.coordinate == name]
        if len(axes) != 1 or axes[0].function.key() != _IDENTITY:
            raise ModelError(
                f"{where}: root coordinate {name} must drive one axis as is to be a free root"
            )
        axis = axes[0]
        (rot if axis.rotation else trans).append(axis.axis)
        order.append(("r", len(rot) - 1) if axis.rotation else ("t", len(trans) - 1))
    if len(rot) != 3 or len(trans) != 3:
        raise ModelError(f"{where}: the root joint needs three rotations and three translations")
    for c in joint.coordinates:
        if c.locked:
            raise ModelError(f"{where}: locked root coordinate {c.name} is not supported")
    return osim_root(
        names,
        tuple(order),
        np.array(rot),
        np.array(trans),
        (joint.parent.R, joint.parent.p),
        np.array([c.default for c in joint.coordinates]),
        where=where,
    )


def _coordinates(doc: OsimDocument, root: JointRecord) -> tuple[Coordinate, ...]:
    """Every coordinate but the root's, in the file's order (OpenSim's CoordinateSet order)."""
    couplings = {c.dependent: Coupling(c.independent, c.function) for c in doc.couplers}
    out = []
    for joint in [j for j in doc.joints if j is not root]:
        for c in joint.coordinates:
            out.append(
                Coordinate(
                    name=c.name,
                    rotational=_rotational(joint, c.name),
                    range=c.range,
                    default=c.default,
                    clamped=c.clamped,
                    locked=c.locked,
                    coupling=couplings.get(c.name),
                )
            )
    names = {c.name for c in out}
    for dependent, coupling in couplings.items():
        for name in (dependent, coupling.independent):
            if name not in names:
                raise ModelError(f"{doc.path}: coupler names coordinate {name!r}, not a joint's")
    return tuple(out)


class _TreeBuilder:
    """Adds Pinocchio joints, bodies and frames, and records each joint's drive."""

    def __init__(self, doc: OsimDocument, coordinates: tuple[Coordinate, ...]) -> None:
        self.doc = doc
        self.model = pin.Model()
        self.index = {c.name: i for i, c in enumerate(coordinates)}
        self.drives: list[Drive] = []
        self.body_joint: dict[str, tuple[int, pin.SE3]] = {}  # body -> (joint, X_joint_body)

    def add_body(self, name: str, joint_id: int, X_joint_body: pin.SE3) -> None:
        record = self.doc.body(name)
        inertia = pin.Inertia(record.mass_kg, record.mass_center_m, _inertia_matrix(record.inertia))
        self.model.appendBodyToJoint(joint_id, inertia, X_joint_body)  # it applies X itself
        previous = self.model.getFrameId(self.model.names[joint_id], pin.FrameType.JOINT)
        frame = pin.Frame(name, joint_id, previous, X_joint_body, pin.FrameType.BODY)
        self.model.addFrame(frame)
        self.body_joint[name] = (joint_id, X_joint_body)

    def add_frame(self, name: str, joint_id: int, placement: pin.SE3) -> None:
        previous = self.model.getFrameId(self.model.names[joint_id], pin.FrameType.JOINT)
        self.model.addFrame(pin.Frame(name, joint_id, previous, placement, pin.FrameType.OP_FRAME))

    def add_joint(self, parent: int, model, placement: pin.SE3, name: str) -> int:
        joint_id = self.model.addJoint(parent, model, placement, name)
        self.model.addJointFrame(joint_id)
        return joint_id

    def root(self, joint: JointRecord) -> None:
        joint_id = self.add_joint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), ROOT_JOINT)
        X_C_M = _se3(joint.child.R, joint.child.p)
        self.add_body(joint.child.body, joint_id, X_C_M.inverse())
        self.add_frame(joint.name, joint_id, pin.SE3.Identity())

    def chain(self, joint: JointRecord) -> None:
        """One OpenSim joint: its moving axes as Pinocchio joints, then its child body."""
        parent_id, X_parent_body = self.body_joint[joint.parent.body]
        current = X_parent_body * _se3(joint.parent.R, joint.parent.p)
        self.add_frame(f"{joint.name}:parent", parent_id, current)
        moving = [a for a in joint.axes if a.coordinate is not None]
        shift = sum(
            (float(a.function.value(0.0)) * a.axis for a in joint.axes if a.coordinate is None
             and not a.rotation),
            np.zeros(3),
        )  # fmt: skip
        current = current * _se3(np.eye(3), shift)
        for axis in [a for a in moving if not a.rotation]:
            parent_id = self._driven(joint, axis, parent_id, current, prismatic=True)
            current = pin.SE3.Identity()
        for axis in [a for a in joint.axes if a.rotation]:
            if axis.coordinate is None:
                R = axis_rotation(axis.axis, float(axis.function.value(0.0)))
                current = current * _se3(R, np.zeros(3))
                continue
            parent_id = self._driven(joint, axis, parent_id, current, prismatic=False)
            current = pin.SE3.Identity()
        self.add_frame(joint.name, parent_id, current)
        X_C_M = _se3(joint.child.R, joint.child.p)
        self.add_body(joint.child.body, parent_id, current * X_C_M.inverse())

    def _driven(self, joint: JointRecord, axis, parent: int, placement, *, prismatic: bool) -> int:
        kind = pin.JointModelPrismaticUnaligned if prismatic else pin.JointModelRevoluteUnaligned
        joint_id = self.add_joint(parent, kind(axis.axis), placement, f"{joint.name}:{axis.name}")
        scale, inner = split_multiplier(axis.function)
        function = None if inner.key() == _IDENTITY else inner
        self.drives.append(Drive(joint_id, self.index[axis.coordinate], function, scale))
        return joint_id


def _inertia_matrix(v: np.ndarray) -> np.ndarray:
    xx, yy, zz, xy, xz, yz = v
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def weld_segments(doc: OsimDocument) -> dict[str, tuple[str, ...]]:
    """Bodies grouped with the body they are welded to (joints without coordinates): the
    groups move as one; each is named after its top body."""
    by_child = {j.child.body: j for j in doc.joints}
    top = {}
    for body in doc.bodies:
        name = body.name
        while name in by_child and not by_child[name].coordinates:
            name = by_child[name].parent.body
        top[body.name] = name
    groups: dict[str, list[str]] = {}
    for body in doc.bodies:
        groups.setdefault(top[body.name], []).append(body.name)
    return {k: tuple(v) for k, v in groups.items()}


def build_osim_model(
    definition: ModelDefinition, *, document: OsimDocument | None = None
) -> HumanModel:
    """The HumanModel of an imported OpenSim model (the definition's .osim, or `document`)."""
    doc = document if document is not None else read_osim(definition.osim_path())
    root_joint, joints = _tree(doc)
    root = _root_joint(root_joint, where=f"{doc.path}: joint {root_joint.name}")
    coordinates = _coordinates(doc, root_joint)
    builder = _TreeBuilder(doc, coordinates)
    builder.root(root_joint)
    for joint in joints:
        builder.chain(joint)
    drives = tuple(sorted(builder.drives, key=lambda d: d.joint_id))
    if [d.joint_id for d in drives] != list(range(2, builder.model.njoints)):
        raise ModelError(f"{doc.path}: internal error: undriven joints")
    human = HumanModel(builder.model, definition, doc.path, coordinates, drives, root)
    human.coordinate_map  # noqa: B018 - validates couplings (loops) now, not at first use
    check_definition(human)
    return human
