"""Read an OpenSim model file (.osim, document versions 30000 to 40600) into plain records.

Only what kinematics, scaling and marker fitting need is read: bodies (mass properties),
joints (parent and child frames, coordinates, transform axes), coordinate coupler constraints
and markers. Version 3 files nest each joint in its child body and name frames by
location_in_parent / orientation_in_parent; version 4 files list joints in a JointSet whose
sockets name PhysicalOffsetFrames. Frame orientations are body-fixed X-Y-Z rotations (rad).
Everything unsupported is a ModelError naming the element and the file.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from roofing_pipeline.errors import ModelError
from roofing_pipeline.osim.layouts import (
    JOINT_TYPES,
    V3Reader,
    V4Reader,
    element_text,
    marker_record,
    xyz_body_fixed,
)
from roofing_pipeline.osim.records import (
    GROUND,
    AxisRecord,
    BodyRecord,
    CoordinateRecord,
    CouplerRecord,
    JointRecord,
    MarkerRecord,
    OsimDocument,
    Placement,
)

MIN_VERSION, MAX_VERSION = 30000, 40600
__all__ = [
    "GROUND", "JOINT_TYPES", "AxisRecord", "BodyRecord", "CoordinateRecord", "CouplerRecord",
    "JointRecord", "MarkerRecord", "OsimDocument", "Placement", "document_from_tree",
    "parse_document", "read_marker_file", "read_osim", "xyz_body_fixed",
]  # fmt: skip


def parse_document(path: str | Path) -> tuple[ET.ElementTree, int]:
    """The parsed XML tree and its document version; ModelError for unreadable files."""
    path = Path(path)
    try:
        tree = ET.parse(path)
    except FileNotFoundError:
        raise ModelError(f"{path}: file not found") from None
    except ET.ParseError as exc:
        raise ModelError(f"{path}: not a readable OpenSim XML document ({exc})") from None
    except OSError as exc:
        raise ModelError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    root = tree.getroot()
    if root.tag != "OpenSimDocument":
        raise ModelError(f"{path}: not an OpenSim document (root element <{root.tag}>)")
    try:
        version = int(root.get("Version", ""))
    except ValueError:
        raise ModelError(f"{path}: OpenSimDocument has no numeric Version") from None
    if not MIN_VERSION <= version <= MAX_VERSION:
        raise ModelError(
            f"{path}: document version {version} is not supported ({MIN_VERSION}-{MAX_VERSION})"
        )
    return tree, version


def read_osim(path: str | Path) -> OsimDocument:
    """Read an .osim model file (see module docstring)."""
    path = Path(path)
    tree, version = parse_document(path)
    return document_from_tree(tree, version, path)


def document_from_tree(tree: ET.ElementTree, version: int, path: Path) -> OsimDocument:
    """The records of a parsed .osim tree; `path` names it in messages and resolves files."""
    model = tree.getroot().find("Model")
    if model is None:
        raise ModelError(f"{path}: no <Model> element")
    units = element_text(model.find("length_units"))
    if units and units.lower() not in ("meters", "meter", "m"):
        raise ModelError(f"{path}: length_units {units!r} are not supported (meters only)")
    reader = V3Reader(path, model) if version < 40000 else V4Reader(path, model)
    bodies = reader.bodies()
    names = {b.name for b in bodies} | {GROUND}
    joints = reader.joints()
    for joint in joints:
        for placement in (joint.parent, joint.child):
            if placement.body not in names:
                raise ModelError(f"{path}: joint {joint.name} names body {placement.body!r}")
    markers = reader.markers(names)
    return OsimDocument(
        path=path,
        version=version,
        name=model.get("name", path.stem),
        bodies=bodies,
        joints=joints,
        couplers=reader.couplers(),
        markers=markers,
    )


def read_marker_file(path: str | Path, doc: OsimDocument) -> tuple[MarkerRecord, ...]:
    """The markers of a MarkerSet document (OpenSim's --markers file) on the bodies of `doc`.

    Markers on offset frames of the model are placed on the frames' bodies."""
    path = Path(path)
    tree, version = parse_document(path)
    holder = tree.getroot().find("MarkerSet")
    if holder is None:
        raise ModelError(f"{path}: no <MarkerSet> element")
    bodies = {b.name for b in doc.bodies} | {GROUND}
    reader = V4Reader(doc.path, parse_document(doc.path)[0].getroot().find("Model"))
    out = []
    for m in holder.findall("objects/Marker"):
        where = f"{path}: marker {m.get('name')}"
        if version < 40000:
            frame = Placement(element_text(m.find("body")) or "", np.eye(3), np.zeros(3))
        else:
            socket = element_text(m.find("socket_parent_frame"))
            base = f"/markerset/{m.get('name')}"  # where OpenSim adds it to the model
            frame = reader.placement(socket, {}, where=where, base=base)
        out.append(marker_record(m, frame, bodies, where=where))
    if not out:
        raise ModelError(f"{path}: the MarkerSet holds no marker")
    return tuple(out)
