"""Apply segment scale factors to the URDF and to the marker set.

A segment's factor s scales uniformly: the origins of joints whose parent link is in the segment,
the visual origins and mesh scales of its links, their mass centres and the marker offsets on
them. With a subject mass, every link's mass becomes m_i * (mass / generic mass), keeping the
generic distribution, and its inertia I_i * (m_i' / m_i) * s^2 (a uniformly scaled rigid body).
"""

from __future__ import annotations

import dataclasses
import xml.etree.ElementTree as ET
from collections.abc import Callable
from pathlib import Path

import numpy as np

from roofing_pipeline.model.definition import ModelDefinition
from roofing_pipeline.model.markerset import MarkerSet

_INERTIA = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _scale_xyz(element: ET.Element | None, s: float) -> None:
    if element is not None and element.get("xyz"):
        element.set("xyz", " ".join(f"{float(v) * s:.9g}" for v in element.get("xyz").split()))


def generic_mass_kg(urdf_path: Path) -> float:
    """Sum of the link masses of a URDF (kg)."""
    root = ET.parse(urdf_path).getroot()
    return sum(float(m.get("value")) for m in root.iter("mass"))


def scale_urdf(
    urdf_path: Path,
    definition: ModelDefinition,
    factors: dict[str, float],
    *,
    mass_kg: float | None = None,
) -> str:
    """The URDF text of the generic model scaled segment by segment (see module docstring)."""
    tree = ET.parse(urdf_path)
    root = tree.getroot()
    link_factor = {
        body: factors[segment] for segment, bodies in definition.segments.items() for body in bodies
    }
    mass_ratio = 1.0 if mass_kg is None else mass_kg / generic_mass_kg(urdf_path)
    for joint in root.iter("joint"):
        parent = joint.find("parent").get("link")
        _scale_xyz(joint.find("origin"), link_factor.get(parent, 1.0))
    for link in root.iter("link"):
        s = link_factor.get(link.get("name"), 1.0)
        for visual in link.iter("visual"):
            _scale_xyz(visual.find("origin"), s)
            mesh = visual.find("geometry/mesh")
            if mesh is not None and mesh.get("scale"):
                mesh.set(
                    "scale", " ".join(f"{float(v) * s:.9g}" for v in mesh.get("scale").split())
                )
        inertial = link.find("inertial")
        if inertial is None:
            continue
        _scale_xyz(inertial.find("origin"), s)
        mass = inertial.find("mass")
        mass.set("value", f"{float(mass.get('value')) * mass_ratio:.9g}")
        inertia = inertial.find("inertia")
        for key in _INERTIA:
            inertia.set(key, f"{float(inertia.get(key)) * mass_ratio * s * s:.9g}")
    root.set("name", f"{root.get('name')}_scaled")
    summary = ", ".join(f"{k}={v:.4f}" for k, v in factors.items())
    root.insert(0, ET.Comment(f" scaled by roofing-pipeline: {summary} "))
    return ET.tostring(root, encoding="unicode", xml_declaration=True)


def scale_markerset(
    markerset: MarkerSet, definition: ModelDefinition, factors: dict[str, float]
) -> MarkerSet:
    """Marker offsets multiplied by the factor of the segment of their body (a new set)."""
    return scale_marker_offsets(markerset, lambda body: factors[definition.segment_of_body(body)])


def scale_marker_offsets(
    markerset: MarkerSet, factor_of: Callable[[str], float | tuple[float, float, float]]
) -> MarkerSet:
    """Marker offsets multiplied element-wise by factor_of(body): one factor, or one per
    axis of the body frame (OpenSim's per-axis scaling). A new set."""
    markers = tuple(
        dataclasses.replace(
            m,
            offset_m=tuple(
                float(v) for v in np.asarray(m.offset_m) * np.asarray(factor_of(m.body))
            ),
        )
        for m in markerset.markers
    )
    return markerset.with_markers(markers)
