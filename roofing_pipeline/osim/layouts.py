"""The two layouts of OpenSim model files: version 3 (joints nested in their child body) and
version 4 (a JointSet whose sockets name PhysicalOffsetFrames), read into records."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from roofing_pipeline.errors import ModelError
from roofing_pipeline.osim.functions import Multiplier, find_function, linear, parse_function
from roofing_pipeline.osim.records import (
    GROUND,
    AxisRecord,
    BodyRecord,
    CoordinateRecord,
    CouplerRecord,
    JointRecord,
    MarkerRecord,
    Placement,
)
from roofing_pipeline.rotations import axis_rotation

_X, _Y, _Z = np.eye(3)
# Joints other than CustomJoint, as transform axes: (rotation?, axis); coordinates in order.
# Checked against OpenSim 4.6 (tests/test_osim_fk.py): rotations are body-fixed.
BUILT_IN_JOINTS = {
    "PinJoint": ((True, _Z),),
    "SliderJoint": ((False, _X),),
    "UniversalJoint": ((True, _X), (True, _Y)),
    "BallJoint": ((True, _X), (True, _Y), (True, _Z)),
    "GimbalJoint": ((True, _X), (True, _Y), (True, _Z)),
    "FreeJoint": ((True, _X), (True, _Y), (True, _Z), (False, _X), (False, _Y), (False, _Z)),
    "PlanarJoint": ((True, _Z), (False, _X), (False, _Y)),
    "WeldJoint": (),
}
JOINT_TYPES = ("CustomJoint", *BUILT_IN_JOINTS)
_AXIS_NAMES = (
    "rotation1",
    "rotation2",
    "rotation3",
    "translation1",
    "translation2",
    "translation3",
)


def xyz_body_fixed(angles: np.ndarray) -> np.ndarray:
    """Rotation of body-fixed X-Y-Z angles (rad): Rx(a) Ry(b) Rz(c)."""
    return (
        axis_rotation(_X, angles[0]) @ axis_rotation(_Y, angles[1]) @ axis_rotation(_Z, angles[2])
    )


def element_text(element: ET.Element | None) -> str | None:
    return None if element is None or element.text is None else element.text.strip()


def _floats(parent: ET.Element, tag: str, n: int, default, *, where: str) -> np.ndarray:
    text = element_text(parent.find(tag))
    if text is None or text == "":
        if default is None:
            raise ModelError(f"{where}: missing <{tag}>")
        return np.array(default, dtype=float)
    try:
        values = np.array([float(v) for v in text.split()])
    except ValueError:
        raise ModelError(f"{where}: <{tag}> must hold numbers, got {text!r}") from None
    if values.shape != (n,) or not np.all(np.isfinite(values)):
        raise ModelError(f"{where}: <{tag}> must hold {n} finite numbers, got {text!r}")
    return values


def _bool(parent: ET.Element, tag: str, default: bool, *, where: str) -> bool:
    text = element_text(parent.find(tag))
    if not text:
        return default
    if text.lower() not in ("true", "false"):
        raise ModelError(f"{where}: <{tag}> must be true or false, got {text!r}")
    return text.lower() == "true"


def _objects(parent: ET.Element | None, set_tag: str) -> list[ET.Element]:
    """Children of <set_tag><objects> (either layout), [] when absent."""
    if parent is None:
        return []
    holder = parent.find(f"{set_tag}/objects")
    return [] if holder is None else list(holder)


def _body_record(element: ET.Element, *, where: str, v3: bool) -> BodyRecord:
    name = element.get("name", "")
    mass = float(_floats(element, "mass", 1, [0.0], where=where)[0])
    com = _floats(element, "mass_center", 3, [0.0, 0.0, 0.0], where=where)
    if v3:
        # OpenSim reads a missing moment as 1 and a missing product as 0 in version 3 files.
        inertia = np.array(
            [
                float(_floats(element, f"inertia_{k}", 1, [d], where=where)[0])
                for k, d in (("xx", 1), ("yy", 1), ("zz", 1), ("xy", 0), ("xz", 0), ("yz", 0))
            ]
        )
    else:
        inertia = _floats(element, "inertia", 6, [0.0] * 6, where=where)
    return BodyRecord(name, mass, com, inertia)


def _coordinate(element: ET.Element, *, where: str) -> CoordinateRecord:
    name = element.get("name", "")
    label = f"{where}: coordinate {name}"
    lo, hi = _floats(element, "range", 2, [-10.0, 10.0], where=label)  # OpenSim's defaults
    if lo > hi:
        raise ModelError(f"{label}: range {lo} > {hi}")
    motion = element_text(element.find("motion_type"))
    return CoordinateRecord(
        name=name,
        default=float(_floats(element, "default_value", 1, [0.0], where=label)[0]),
        range=(float(lo), float(hi)),
        clamped=_bool(element, "clamped", False, where=label),
        locked=_bool(element, "locked", False, where=label),
        motion_type=motion.lower() if motion else None,
    )


def _axes(joint: ET.Element, coords: tuple[str, ...], *, where: str) -> tuple[AxisRecord, ...]:
    """Transform axes of a joint: a CustomJoint's SpatialTransform or a built-in joint's."""
    kind = joint.tag
    if kind != "CustomJoint":
        spec = BUILT_IN_JOINTS[kind]
        if len(coords) != len(spec):
            raise ModelError(f"{where}: a {kind} needs {len(spec)} coordinates, has {len(coords)}")
        identity = linear(1.0, 0.0)
        return tuple(
            AxisRecord(f"axis{k + 1}", rot, axis, coords[k], identity)
            for k, (rot, axis) in enumerate(spec)
        )
    transform = joint.find("SpatialTransform")
    if transform is None:
        raise ModelError(f"{where}: CustomJoint without <SpatialTransform>")
    by_name = {ta.get("name"): ta for ta in transform.iter("TransformAxis")}
    out = []
    for k, name in enumerate(_AXIS_NAMES):
        ta = by_name.get(name)
        if ta is None:
            continue
        label = f"{where} {name}"
        axis = _floats(ta, "axis", 3, None, where=label)
        if np.linalg.norm(axis) < 1e-12:
            raise ModelError(f"{label}: zero axis")
        names = tuple((element_text(ta.find("coordinates")) or "").split())
        element = find_function(ta, "function", where=label)
        # A transform axis without a function does not move (checked against OpenSim 4.6).
        function = linear(0.0, 0.0) if element is None else parse_function(element, where=label)
        if len(names) > 1 and not function.is_constant():
            raise ModelError(f"{label}: functions of several coordinates are not supported")
        for n in names:
            if n not in coords:
                raise ModelError(f"{label}: coordinate {n!r} is not one of the joint's")
        coordinate = names[0] if names and not function.is_constant() else None
        out.append(AxisRecord(name, k < 3, axis / np.linalg.norm(axis), coordinate, function))
    return tuple(out)


class V4Reader:
    """OpenSim 4 layout: Ground, BodySet, JointSet with PhysicalOffsetFrames."""

    def __init__(self, path: Path, model: ET.Element) -> None:
        self.path, self.model = path, model
        self.frames = {f.get("name"): f for f in model.iter("PhysicalOffsetFrame")}
        self.paths = _component_paths(model)
        self.by_path = {v: k for k, v in self.paths.items() if k.tag == "PhysicalOffsetFrame"}

    def bodies(self) -> tuple[BodyRecord, ...]:
        where = f"{self.path}: body"
        return tuple(
            _body_record(b, where=f"{where} {b.get('name')}", v3=False)
            for b in _objects(self.model, "BodySet")
            if b.tag == "Body"
        )

    def placement(
        self, socket: str | None, local: dict, *, where: str, base: str = ""
    ) -> Placement:
        """Resolve a frame path (a body, ground or an offset frame) to a body placement.

        A path is absolute or relative to `base`, the path of the component naming it; frame
        names repeat across joints (each joint's pelvis_offset), so paths decide first."""
        if not (socket or "").strip("/"):
            raise ModelError(f"{where}: empty frame path")
        path = _resolve(base, socket)
        name = path.split("/")[-1]
        frame = self.by_path.get(path)
        names_a_body = path == f"/{GROUND}" or path == f"/bodyset/{name}"
        if frame is None and not names_a_body:  # a path that resolves to nothing: by name
            frame = local.get(name, self.frames.get(name))
        if frame is None:
            return Placement(name, np.eye(3), np.zeros(3))
        parent = self.placement(
            element_text(frame.find("socket_parent")), local, where=where, base=self.paths[frame]
        )
        R = xyz_body_fixed(_floats(frame, "orientation", 3, [0, 0, 0], where=where))
        p = _floats(frame, "translation", 3, [0, 0, 0], where=where)
        return Placement(parent.body, parent.R @ R, parent.p + parent.R @ p)

    def joints(self) -> tuple[JointRecord, ...]:
        out = []
        for j in _objects(self.model, "JointSet"):
            where = f"{self.path}: joint {j.get('name')}"
            if j.tag not in JOINT_TYPES:
                raise ModelError(f"{where}: joint type {j.tag} is not supported")
            local = {f.get("name"): f for f in j.findall("frames/PhysicalOffsetFrame")}
            base = self.paths.get(j, "")
            coords = tuple(_coordinate(c, where=where) for c in j.findall("coordinates/Coordinate"))
            out.append(
                JointRecord(
                    name=j.get("name", ""),
                    type=j.tag,
                    parent=self.placement(
                        element_text(j.find("socket_parent_frame")), local, where=where, base=base
                    ),
                    child=self.placement(
                        element_text(j.find("socket_child_frame")), local, where=where, base=base
                    ),
                    coordinates=coords,
                    axes=_axes(j, tuple(c.name for c in coords), where=where),
                )
            )
        return tuple(out)

    def couplers(self) -> tuple[CouplerRecord, ...]:
        return _couplers(self.path, self.model, v3=False)

    def markers(self, bodies: set[str]) -> tuple[MarkerRecord, ...]:
        out = []
        for m in _objects(self.model, "MarkerSet"):
            where = f"{self.path}: marker {m.get('name')}"
            socket = element_text(m.find("socket_parent_frame"))
            frame = self.placement(socket, {}, where=where, base=self.paths.get(m, ""))
            out.append(marker_record(m, frame, bodies, where=where))
        return tuple(out)


def _component_paths(model: ET.Element) -> dict[ET.Element, str]:
    """OpenSim's absolute path of every named element below <Model> (/jointset/hip_r,
    /bodyset/femur_r/knee_frame): the names above it; property holders (objects, frames,
    components) add nothing, an unnamed set its lower-case type (bodyset)."""
    out: dict[ET.Element, str] = {}

    def walk(element: ET.Element, path: str) -> None:
        for child in element:
            if not isinstance(child.tag, str):
                continue
            name = child.get("name") or (child.tag.lower() if child.tag.endswith("Set") else "")
            below = f"{path}/{name}" if name else path
            if name:
                out[child] = below
            walk(child, below)

    walk(model, "")
    return out


def _resolve(base: str, socket: str) -> str:
    """An absolute path from a socket path, absolute or relative to the component at `base`."""
    parts = [] if socket.startswith("/") else base.split("/")
    for part in socket.split("/"):
        if part == "..":
            parts = parts[:-1]
        elif part not in ("", "."):
            parts.append(part)
    return "/" + "/".join(p for p in parts if p)


class V3Reader:
    """OpenSim 3 layout: every Body (ground included) in BodySet, its Joint inside it."""

    def __init__(self, path: Path, model: ET.Element) -> None:
        self.path, self.model = path, model

    def _bodies(self) -> list[ET.Element]:
        return [b for b in _objects(self.model, "BodySet") if b.tag == "Body"]

    def bodies(self) -> tuple[BodyRecord, ...]:
        return tuple(
            _body_record(b, where=f"{self.path}: body {b.get('name')}", v3=True)
            for b in self._bodies()
            if b.get("name") != GROUND
        )

    def joints(self) -> tuple[JointRecord, ...]:
        out = []
        for body in self._bodies():
            holder = body.find("Joint")
            if holder is None or len(holder) == 0:
                continue
            j = holder[0]
            where = f"{self.path}: joint {j.get('name')}"
            if j.tag not in JOINT_TYPES:
                raise ModelError(f"{where}: joint type {j.tag} is not supported")
            if _bool(j, "reverse", False, where=where):
                raise ModelError(f"{where}: reversed joints are not supported")
            parent = element_text(j.find("parent_body")) or ""
            coords = tuple(
                _coordinate(c, where=where) for c in j.findall("CoordinateSet/objects/Coordinate")
            )
            out.append(
                JointRecord(
                    name=j.get("name", ""),
                    type=j.tag,
                    parent=self._frame(j, parent, "location_in_parent", "orientation_in_parent"),
                    child=self._frame(j, body.get("name", ""), "location", "orientation"),
                    coordinates=coords,
                    axes=_axes(j, tuple(c.name for c in coords), where=where),
                )
            )
        return tuple(out)

    def _frame(self, joint: ET.Element, body: str, loc: str, ori: str) -> Placement:
        where = f"{self.path}: joint {joint.get('name')}"
        R = xyz_body_fixed(_floats(joint, ori, 3, [0, 0, 0], where=where))
        return Placement(body, R, _floats(joint, loc, 3, [0, 0, 0], where=where))

    def couplers(self) -> tuple[CouplerRecord, ...]:
        return _couplers(self.path, self.model, v3=True)

    def markers(self, bodies: set[str]) -> tuple[MarkerRecord, ...]:
        out = []
        for m in _objects(self.model, "MarkerSet"):
            where = f"{self.path}: marker {m.get('name')}"
            frame = Placement(element_text(m.find("body")) or "", np.eye(3), np.zeros(3))
            out.append(marker_record(m, frame, bodies, where=where))
        return tuple(out)


def marker_record(m: ET.Element, frame: Placement, bodies: set[str], *, where: str) -> MarkerRecord:
    if frame.body not in bodies:
        raise ModelError(f"{where}: body {frame.body!r} does not exist in the model")
    location = _floats(m, "location", 3, [0, 0, 0], where=where)
    return MarkerRecord(
        name=m.get("name", ""),
        body=frame.body,
        location_m=frame.p + frame.R @ location,
        fixed=_bool(m, "fixed", False, where=where),
    )


def _couplers(path: Path, model: ET.Element, *, v3: bool) -> tuple:
    out = []
    for c in _objects(model, "ConstraintSet"):
        where = f"{path}: constraint {c.get('name')}"
        if v3:
            active = not _bool(c, "isDisabled", False, where=where)
        else:
            active = _bool(c, "isEnforced", True, where=where)
        if not active:
            continue
        if c.tag != "CoordinateCouplerConstraint":
            raise ModelError(f"{where}: constraint type {c.tag} is not supported")
        independent = (element_text(c.find("independent_coordinate_names")) or "").split()
        dependent = element_text(c.find("dependent_coordinate_name")) or ""
        if len(independent) != 1 or not dependent:
            raise ModelError(f"{where}: needs one independent and one dependent coordinate")
        element = find_function(c, "coupled_coordinates_function", where=where)
        if element is None:
            raise ModelError(f"{where}: no coupled_coordinates_function")
        function = parse_function(element, where=where)
        scale = float(_floats(c, "scale_factor", 1, [1.0], where=where)[0])
        if scale != 1.0:
            function = Multiplier(scale, function)
        out.append(CouplerRecord(c.get("name", ""), dependent, independent[0], function))
    return tuple(out)
