"""Write a model document's MarkerSet, in the layout of the document's version."""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from collections.abc import Iterable

from roofing_pipeline.osim.records import GROUND, MarkerRecord


def _marker_element(marker: MarkerRecord, version: int) -> ET.Element:
    element = ET.Element("Marker", {"name": marker.name})
    if version < 40000:  # versions 2 and 3: the body by name
        ET.SubElement(element, "body").text = marker.body
    else:
        frame = f"/{GROUND}" if marker.body == GROUND else f"/bodyset/{marker.body}"
        ET.SubElement(element, "socket_parent_frame").text = frame
    ET.SubElement(element, "location").text = " ".join(repr(float(v)) for v in marker.location_m)
    ET.SubElement(element, "fixed").text = "true" if marker.fixed else "false"
    return element


def with_markers(
    tree: ET.ElementTree, version: int, markers: Iterable[MarkerRecord]
) -> ET.ElementTree:
    """A copy of the model document `tree` whose MarkerSet holds `markers` (locations in m in
    their body frames), written as a document of `version` writes them."""
    out = copy.deepcopy(tree)
    model = out.getroot().find("Model")
    for old in model.findall("MarkerSet"):
        model.remove(old)
    holder = ET.SubElement(model, "MarkerSet", {"name": "markerset"})
    objects = ET.SubElement(holder, "objects")
    for marker in markers:
        objects.append(_marker_element(marker, version))
    ET.SubElement(holder, "groups")
    return out


def merged_markers(
    own: tuple[MarkerRecord, ...], given: tuple[MarkerRecord, ...]
) -> tuple[MarkerRecord, ...]:
    """The model's markers updated by a marker file's, as OpenSim's GenericModelMaker does
    (Model::updateMarkerSet): a marker of the file replaces the model's of the same name,
    the file's others are added after the model's."""
    by_name = {m.name: m for m in given}
    kept = tuple(by_name.pop(m.name, m) for m in own)
    return kept + tuple(m for m in given if m.name in by_name)
