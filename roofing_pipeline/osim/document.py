"""Read an OpenSim model file (.osim, document versions 20000 to 40600, bare roots) into records.

Only what kinematics, scaling and marker fitting need is read: bodies (mass properties),
joints (parent and child frames, coordinates, transform axes), coordinate coupler constraints
and markers. Version 2 and 3 files nest each joint in its child body and name frames by
location_in_parent / orientation_in_parent; version 4 files list joints in a JointSet whose
sockets name PhysicalOffsetFrames (osim.xmldoc reads the document, osim.layouts the layouts).
Frame orientations are body-fixed X-Y-Z rotations (rad). Everything unsupported is a
ModelError naming the element and the file.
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
from roofing_pipeline.osim.xmldoc import Document, parse_document

__all__ = [
    "GROUND", "JOINT_TYPES", "AxisRecord", "BodyRecord", "CoordinateRecord", "CouplerRecord",
    "Document", "JointRecord", "MarkerRecord", "OsimDocument", "Placement", "document_from_tree",
    "parse_document", "read_marker_file", "read_osim", "xyz_body_fixed",
]  # fmt: skip


def read_osim(path: str | Path, *, note: bool = False) -> OsimDocument:
    """Read an .osim model file (see module docstring); `note`: say once when its layout is
    older than OpenSim 4's (osim.xmldoc.DocumentNote)."""
    path = Path(path)
    document = parse_document(path, expect=("Model",), note=note)
    return document_from_tree(document.tree, document.version, path)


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


def read_marker_file(
    path: str | Path, doc: OsimDocument, *, note: bool = False, model: ET.Element | None = None
) -> tuple[MarkerRecord, ...]:
    """The markers of a MarkerSet document (OpenSim's --markers file) on the bodies of `doc`;
    model: doc's parsed <Model> when the caller has it (else doc.path is parsed again).

    Markers on offset frames of the model are placed on the frames' bodies; a version 2 or 3
    marker names its body (<body>), a version 4 one its frame (socket_parent_frame)."""
    path = Path(path)
    holder = parse_document(path, expect=("MarkerSet",), note=note).object
    bodies = {b.name for b in doc.bodies} | {GROUND}
    if model is None:
        model = parse_document(doc.path, expect=("Model",)).object
    reader = V4Reader(doc.path, model)
    out = []
    for m in holder.findall("objects/Marker"):
        where = f"{path}: marker {m.get('name')}"
        socket = element_text(m.find("socket_parent_frame"))
        if socket is None:
            frame = Placement(element_text(m.find("body")) or "", np.eye(3), np.zeros(3))
        else:
            base = f"/markerset/{m.get('name')}"  # where OpenSim adds it to the model
            frame = reader.placement(socket, {}, where=where, base=base)
        out.append(marker_record(m, frame, bodies, where=where))
    if not out:
        raise ModelError(f"{path}: the MarkerSet holds no marker")
    return tuple(out)
