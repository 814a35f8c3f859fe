"""OpenSim model descriptions (records) written as .osim XML text, in the version-4 or the
version-3 layout, for tests (tests/osim_models.py holds the test model).

Version 4: Ground, BodySet, JointSet whose joints own PhysicalOffsetFrames named after their
bodies (pelvis_offset), sockets by path. Version 3: ground is a body, each joint sits in its
child body with location_in_parent / orientation_in_parent / location / orientation, its
coordinates in a CoordinateSet with motion_type, functions wrapped (<function><SimmSpline>),
ConstraintSet with isDisabled, markers on bodies (a marker on an offset frame is written at the
same point of its body).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

V4, V3 = 40000, 30000


@dataclass(frozen=True)
class Fn:
    """An OpenSim Function element: tag, child fields (name, text), optional inner function."""

    tag: str
    fields: tuple[tuple[str, str], ...] = ()
    inner: Fn | None = None


@dataclass(frozen=True)
class Coord:
    """motion: the motion_type a version-3 file states (OpenSim 4.6 ignores it)."""

    name: str
    range: tuple[float, float]
    default: float = 0.0
    clamped: bool = True
    locked: bool = False
    motion: str = "rotational"


@dataclass(frozen=True)
class Axis:
    """A CustomJoint TransformAxis; function None writes none (the axis does not move)."""

    name: str
    axis: tuple[float, float, float]
    coordinate: str | None
    function: Fn | None


@dataclass(frozen=True)
class Offset:
    """A frame fixed on a body: translation (m) and body-fixed X-Y-Z orientation (rad)."""

    translation: tuple[float, float, float]
    orientation: tuple[float, float, float]


@dataclass(frozen=True)
class Joint:
    """parent_offset / child_offset None: the joint frame is the body frame itself."""

    name: str
    type: str
    parent: str
    child: str
    parent_offset: Offset | None
    child_offset: Offset | None
    coordinates: tuple[Coord, ...] = ()
    axes: tuple[Axis, ...] = ()


@dataclass(frozen=True)
class Body:
    """mass (kg), mass centre (m, body frame), inertia about it: xx yy zz xy xz yz (kg m^2)."""

    name: str
    mass: float
    mass_center: tuple[float, float, float]
    inertia: tuple[float, float, float, float, float, float]


@dataclass(frozen=True)
class BodyFrame:
    """A PhysicalOffsetFrame among a body's components; parent: the body or another frame.
    relative: name the parent by the relative path ".." (as OpenSim's API writes it)."""

    name: str
    body: str
    parent: str
    offset: Offset
    relative: bool = False


@dataclass(frozen=True)
class Marker:
    """location (m) in the frame at path `frame` (a body's or a joint's offset frame) or,
    frame None, in the body frame."""

    name: str
    body: str
    location: tuple[float, float, float]
    fixed: bool = False
    frame: str | None = None


@dataclass(frozen=True)
class Coupler:
    name: str
    dependent: str
    independent: str
    function: Fn
    scale_factor: float = 1.0
    enforced: bool = True


@dataclass(frozen=True)
class ModelSpec:
    """A whole model: bodies in parent-before-child order, one joint per body."""

    bodies: tuple[Body, ...]
    joints: tuple[Joint, ...]
    couplers: tuple[Coupler, ...]
    body_frames: tuple[BodyFrame, ...]
    markers: tuple[Marker, ...]


def _num(values) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(values))


def linear(slope: float, intercept: float) -> Fn:
    return Fn("LinearFunction", (("coefficients", _num([slope, intercept])),))


def constant(value: float) -> Fn:
    return Fn("Constant", (("value", _num(value)),))


def points(tag: str, x, y, *extra: tuple[str, str]) -> Fn:
    return Fn(tag, (*extra, ("x", _num(x)), ("y", _num(y))))


def polynomial(*highest_first: float) -> Fn:
    return Fn("PolynomialFunction", (("coefficients", _num(highest_first)),))


def multiplier(scale: float, inner: Fn) -> Fn:
    return Fn("MultiplierFunction", (("scale", _num(scale)),), inner)


# ---------------------------------------------------------------------------------------------
# Paths and frames


def _path(body: str) -> str:
    return "/ground" if body == "ground" else f"/bodyset/{body}"


def _frame_path(spec: ModelSpec, name: str) -> str:
    """Absolute path of a body frame, or of the body itself."""
    for f in spec.body_frames:
        if f.name == name:
            return f"{_path(f.body)}/{name}"
    return _path(name)


def _xyz(angles) -> np.ndarray:
    """Body-fixed X-Y-Z rotation (OpenSim's frame orientation convention)."""
    out = np.eye(3)
    for (i, j), angle in zip(((1, 2), (2, 0), (0, 1)), angles, strict=True):
        c, s = np.cos(angle), np.sin(angle)
        R = np.eye(3)
        R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
        out = out @ R
    return out


def _frames(spec: ModelSpec) -> dict[str, tuple[str, Offset]]:
    """Every offset frame by path: (the path of its parent frame, its offset there)."""
    out = {
        f"{_path(f.body)}/{f.name}": (_frame_path(spec, f.parent), f.offset)
        for f in spec.body_frames
    }
    for j in spec.joints:
        for body, offset in ((j.parent, j.parent_offset), (j.child, j.child_offset)):
            if offset is not None:
                out[f"/jointset/{j.name}/{body}_offset"] = (_path(body), offset)
    return out


def marker_in_body(spec: ModelSpec, marker: Marker) -> np.ndarray:
    """A marker's location in its body frame (m), through its chain of offset frames."""
    p, frames, path = np.array(marker.location), _frames(spec), marker.frame
    while path in frames:
        path, offset = frames[path]
        p = np.array(offset.translation) + _xyz(offset.orientation) @ p
    return p


# ---------------------------------------------------------------------------------------------
# XML


def _flag(value: bool) -> str:
    return "true" if value else "false"


def _typed(fn: Fn, name: str, version: int) -> str:
    body = "".join(f"<{k}>{v}</{k}>" for k, v in fn.fields)
    if fn.inner is not None:  # MultiplierFunction's object pointer: wrapped in both layouts
        inner_name = "function" if version >= V4 else ""
        body = f"<function>{_typed(fn.inner, inner_name, version)}</function>{body}"
    return f'<{fn.tag} name="{name}">{body}</{fn.tag}>'


def _function(fn: Fn, prop: str, version: int, *, pointer: bool = False) -> str:
    """Version 4 names the typed element after the property; version 3, and object-pointer
    properties in both (OpenSim 4.6 finds no function in a coupler's named element), wrap it."""
    if version >= V4 and not pointer:
        return _typed(fn, prop, version)
    return f"<{prop}>{_typed(fn, '', version)}</{prop}>"


def _coordinate(c: Coord, version: int) -> str:
    motion = f"<motion_type>{c.motion}</motion_type>" if version < V4 else ""
    return (
        f'<Coordinate name="{c.name}">{motion}<default_value>{_num(c.default)}</default_value>'
        f"<range>{_num(c.range)}</range><clamped>{_flag(c.clamped)}</clamped>"
        f"<locked>{_flag(c.locked)}</locked></Coordinate>"
    )


def _spatial_transform(joint: Joint, version: int) -> str:
    if joint.type != "CustomJoint":
        return ""
    axes = []
    for a in joint.axes:
        function = "" if a.function is None else _function(a.function, "function", version)
        axes.append(
            f'<TransformAxis name="{a.name}"><coordinates>{a.coordinate or ""}</coordinates>'
            f"<axis>{_num(a.axis)}</axis>{function}</TransformAxis>"
        )
    return f"<SpatialTransform>{''.join(axes)}</SpatialTransform>"


def _offset_frame(name: str, parent_path: str, offset: Offset) -> str:
    return (
        f'<PhysicalOffsetFrame name="{name}"><socket_parent>{parent_path}</socket_parent>'
        f"<translation>{_num(offset.translation)}</translation>"
        f"<orientation>{_num(offset.orientation)}</orientation></PhysicalOffsetFrame>"
    )


def _joint_v4(joint: Joint) -> str:
    frames, sockets = [], []
    for body, offset in ((joint.parent, joint.parent_offset), (joint.child, joint.child_offset)):
        if offset is None:
            sockets.append(_path(body))
        else:  # named after the body, as OpenSim does: pelvis_offset repeats across joints
            frames.append(_offset_frame(f"{body}_offset", _path(body), offset))
            sockets.append(f"{body}_offset")
    coords = "".join(_coordinate(c, V4) for c in joint.coordinates)
    return (
        f'<{joint.type} name="{joint.name}"><socket_parent_frame>{sockets[0]}'
        f"</socket_parent_frame><socket_child_frame>{sockets[1]}</socket_child_frame>"
        f"<coordinates>{coords}</coordinates><frames>{''.join(frames)}</frames>"
        f"{_spatial_transform(joint, V4)}</{joint.type}>"
    )


def _joint_v3(joint: Joint) -> str:
    zero = Offset((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    parent, child = joint.parent_offset or zero, joint.child_offset or zero
    coords = "".join(_coordinate(c, V3) for c in joint.coordinates)
    return (
        f'<{joint.type} name="{joint.name}"><parent_body>{joint.parent}</parent_body>'
        f"<location_in_parent>{_num(parent.translation)}</location_in_parent>"
        f"<orientation_in_parent>{_num(parent.orientation)}</orientation_in_parent>"
        f"<location>{_num(child.translation)}</location>"
        f"<orientation>{_num(child.orientation)}</orientation>"
        f"<CoordinateSet><objects>{coords}</objects></CoordinateSet><reverse>false</reverse>"
        f"{_spatial_transform(joint, V3)}</{joint.type}>"
    )


def _body_v4(spec: ModelSpec, b: Body) -> str:
    own = [f for f in spec.body_frames if f.body == b.name]
    frames = "".join(
        _offset_frame(f.name, ".." if f.relative else _frame_path(spec, f.parent), f.offset)
        for f in own
    )
    components = f"<components>{frames}</components>" if own else ""
    return (
        f'<Body name="{b.name}">{components}<mass>{_num(b.mass)}</mass>'
        f"<mass_center>{_num(b.mass_center)}</mass_center><inertia>{_num(b.inertia)}</inertia>"
        "</Body>"
    )


def _body_v3(b: Body, joint: Joint) -> str:
    names = ("xx", "yy", "zz", "xy", "xz", "yz")
    inertia = "".join(
        f"<inertia_{k}>{_num(v)}</inertia_{k}>" for k, v in zip(names, b.inertia, strict=True)
    )
    return (
        f'<Body name="{b.name}"><mass>{_num(b.mass)}</mass><mass_center>{_num(b.mass_center)}'
        f"</mass_center>{inertia}<Joint>{_joint_v3(joint)}</Joint></Body>"
    )


def _coupler(c: Coupler, version: int) -> str:
    if version >= V4:
        active = f"<isEnforced>{_flag(c.enforced)}</isEnforced>"
    else:
        active = f"<isDisabled>{_flag(not c.enforced)}</isDisabled>"
    return (
        f'<CoordinateCouplerConstraint name="{c.name}">{active}'
        f"{_function(c.function, 'coupled_coordinates_function', version, pointer=True)}"
        f"<independent_coordinate_names>{c.independent}</independent_coordinate_names>"
        f"<dependent_coordinate_name>{c.dependent}</dependent_coordinate_name>"
        f"<scale_factor>{_num(c.scale_factor)}</scale_factor></CoordinateCouplerConstraint>"
    )


def _marker(spec: ModelSpec, m: Marker, version: int) -> str:
    if version >= V4:
        where = f"<socket_parent_frame>{m.frame or _path(m.body)}</socket_parent_frame>"
        location = m.location
    else:  # no offset frames in version 3: the same point, in the body frame
        where, location = f"<body>{m.body}</body>", marker_in_body(spec, m)
    return (
        f'<Marker name="{m.name}">{where}<location>{_num(location)}</location>'
        f"<fixed>{_flag(m.fixed)}</fixed></Marker>"
    )


def model_xml(spec: ModelSpec, version: int, *, name: str) -> str:
    """`spec` as .osim text in the version-4 (40000) or version-3 (30000) layout."""
    header = (
        f'<?xml version="1.0" encoding="UTF-8" ?>\n<OpenSimDocument Version="{version}">'
        f'<Model name="{name}"><length_units>meters</length_units><force_units>N</force_units>'
        "<gravity>0 -9.80665 0</gravity>"
    )
    if version >= V4:
        bodies = "".join(_body_v4(spec, b) for b in spec.bodies)
        joints = "".join(_joint_v4(j) for j in spec.joints)
        middle = (
            f'<Ground name="ground" /><BodySet name="bodyset"><objects>{bodies}</objects>'
            f'</BodySet><JointSet name="jointset"><objects>{joints}</objects></JointSet>'
        )
    else:  # ground is a body; each joint lives in its child body
        by_child = {j.child: j for j in spec.joints}
        bodies = "".join(_body_v3(b, by_child[b.name]) for b in spec.bodies)
        ground = '<Body name="ground"><mass>0</mass><Joint /></Body>'
        middle = f"<BodySet><objects>{ground}{bodies}</objects></BodySet>"
    constraints = "".join(_coupler(c, version) for c in spec.couplers)
    markers = "".join(_marker(spec, m, version) for m in spec.markers)
    return (
        f"{header}{middle}<ConstraintSet><objects>{constraints}</objects></ConstraintSet>"
        f"<MarkerSet><objects>{markers}</objects></MarkerSet></Model></OpenSimDocument>\n"
    )
