"""Scale an OpenSim model as OpenSim's ScaleTool does (ModelScaler and Model::scale).

Factors: each measurement's factor is the mean over its marker pairs of the pair's distance
averaged over the static frames divided by its distance on the generic model in its default
pose; it is given to each listed body along the listed axes (a later measurement overrides an
earlier one), bodies in no measurement keep 1. Manual scales (OpenSim's ScaleSet) apply in
the scaling order. A pair seen in no static frame is left out and reported (OpenSim drops the
whole measurement).

Scaling (the document is edited, so the scaled .osim and the scaled model are one): every
frame offset and marker location is multiplied element-wise by its body's factors, v3 joint
locations likewise; each CustomJoint translation function that is not the identity is wrapped
in a MultiplierFunction of |axis| . s_parent; mass centres scale element-wise; inertias as
Body::scaleInertialProperties (exact for uniform factors, a cylinder model otherwise); masses
scale with s_x s_y s_z unless the mass distribution is preserved, then all masses (and
inertias) by subject mass / total mass.
"""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.errors import MarkerError
from roofing_pipeline.markers.trajectories import MarkerTrajectories
from roofing_pipeline.model.human import HumanModel
from roofing_pipeline.model.markerset import MarkerSet
from roofing_pipeline.model.scaling import (
    PairMeasurement,
    measurement_pairs,
    model_marker_positions,
)
from roofing_pipeline.osim.document import GROUND
from roofing_pipeline.osim.functions import find_function

AXES = "XYZ"


@dataclass(frozen=True)
class BodyFactors:
    """Scale factors per body and axis (dimensionless) and how each was obtained.

    factors: body -> (sx, sy, sz); sources: body -> per axis "measured:<name>", "manual" or
    "unscaled"; pairs: every pair used; missing_pairs: (measurement, a, b) seen in no frame.
    """

    factors: dict[str, tuple[float, float, float]]
    sources: dict[str, tuple[str, str, str]]
    pairs: tuple[PairMeasurement, ...]
    missing_pairs: tuple[tuple[str, str, str], ...]


def measure_body_factors(
    static: MarkerTrajectories,
    human: HumanModel,
    markerset: MarkerSet,
    *,
    manual: dict[str, tuple[float, float, float]] | None = None,
    scaling_order: tuple[str, ...] = ("measurements",),
) -> BodyFactors:
    """Per-body, per-axis factors from the static frames (markers in metres)."""
    bodies = [f.name for f in human.model.frames if f.type.name == "BODY"]
    factors = {b: [1.0, 1.0, 1.0] for b in bodies}
    sources = {b: ["unscaled"] * 3 for b in bodies}
    virtual = model_marker_positions(human, markerset, human.neutral_q())
    pairs, missing = [], []
    for step in scaling_order:
        if step == "manualScale":
            for body, values in (manual or {}).items():
                if body not in factors:
                    raise MarkerError(f"manual scale names body {body!r}, not in the model")
                factors[body], sources[body] = [float(v) for v in values], ["manual"] * 3
            continue
        for meas in markerset.measurements:
            found, lost = measurement_pairs(static, meas, virtual)
            pairs, missing = pairs + found, missing + lost
            if not found:
                continue
            value = float(np.mean([pair.ratio for pair in found]))
            for body in meas.segments:
                for axis in meas.axes_of(body):
                    k = AXES.index(axis)
                    factors[body][k], sources[body][k] = value, f"measured:{meas.name}"
    if not pairs and not manual:
        raise MarkerError(
            f"{static.metadata.source_file}: no scale measurement pair of marker set "
            f"{markerset.name!r} is present in the static trial"
        )
    return BodyFactors(
        {b: tuple(v) for b, v in factors.items()},
        {b: tuple(v) for b, v in sources.items()},
        tuple(pairs),
        tuple(missing),
    )


def _vector(element: ET.Element | None) -> np.ndarray | None:
    if element is None or not (element.text or "").split():
        return None
    return np.array([float(v) for v in element.text.split()])


def _set(element: ET.Element, values) -> None:
    element.text = " ".join(repr(float(v)) for v in values)


def _scale_child(parent: ET.Element, tag: str, s: np.ndarray) -> None:
    child = parent.find(tag)
    values = _vector(child)
    if values is not None and values.shape == (3,):
        _set(child, values * s)


def scaled_inertia(inertia6: np.ndarray, mass_kg: float, s: np.ndarray, *, scale_mass: bool):
    """Inertia (xx yy zz xy xz yz) after Body::scaleInertialProperties with factors s."""
    I = inertia6.astype(float).copy()
    mass_factor = abs(s[0] * s[1] * s[2])
    new_mass = mass_kg * mass_factor if scale_mass else mass_kg
    if new_mass <= np.finfo(float).eps:
        return np.zeros(6)
    if np.allclose(s, s[0], rtol=1e-12, atol=0):
        return I * (mass_factor if scale_mass else 1.0) * s[0] * s[0]
    diag = I[:3]
    axis = 0 if diag[0] <= diag[1] and diag[0] <= diag[2] else (1 if diag[1] <= diag[2] else 2)
    radius = np.sqrt(max(2.0 * diag[axis] / mass_kg, 0.0))
    other = 1 if axis == 0 else 0
    length = np.sqrt(max(12.0 * (diag[other] - 0.25 * mass_kg * radius**2) / mass_kg, 0.0))
    length *= s[axis]
    rest = [k for k in range(3) if k != axis]
    rad_sqr = radius * s[rest[0]] * radius * s[rest[1]]
    out = np.empty(6)
    for k in range(3):
        out[k] = (
            0.5 * new_mass * rad_sqr
            if k == axis
            else new_mass * (length**2 / 12.0 + 0.25 * rad_sqr)
        )
    products = np.array([s[0] * s[1], s[0] * s[2], s[1] * s[2]])
    out[3:] = I[3:] * products * (mass_factor if scale_mass else 1.0)
    return out


class _Scaler:
    """Edits one .osim tree (v3 or v4 layout) in place: see the module docstring."""

    def __init__(self, tree: ET.ElementTree, version: int, factors: dict) -> None:
        self.tree, self.version = tree, version
        self.model = tree.getroot().find("Model")
        self.factors = {b: np.asarray(f, float) for b, f in factors.items()}
        self.frames = {f.get("name"): f for f in self.model.iter("PhysicalOffsetFrame")}

    def s(self, body: str) -> np.ndarray:
        return self.factors.get(body, np.ones(3))

    def base_body(self, socket: str | None, local: dict) -> str:
        name = (socket or "").rstrip("/").split("/")[-1]
        frame = local.get(name, self.frames.get(name))
        if frame is None:
            return name
        return self.base_body((frame.findtext("socket_parent") or "").strip(), local)

    def offset_frames(self) -> None:
        for holder in self.model.iter():
            local = {f.get("name"): f for f in holder.findall("frames/PhysicalOffsetFrame")}
            for frame in local.values():
                body = self.base_body((frame.findtext("socket_parent") or "").strip(), local)
                _scale_child(frame, "translation", self.s(body))

    def v3_joints(self) -> None:
        for body in self.model.findall("BodySet/objects/Body"):
            for joint in body.findall("Joint/*"):
                parent = (joint.findtext("parent_body") or "").strip()
                _scale_child(joint, "location_in_parent", self.s(parent))
                _scale_child(joint, "location", self.s(body.get("name", "")))

    def markers(self) -> None:
        for marker in self.model.findall("MarkerSet/objects/Marker"):
            if self.version < 40000:
                body = (marker.findtext("body") or "").strip()
            else:
                body = self.base_body((marker.findtext("socket_parent_frame") or "").strip(), {})
            _scale_child(marker, "location", self.s(body))

    def translation_functions(self) -> None:
        for joint in self.model.iter("CustomJoint"):
            if self.version < 40000:
                parent = (joint.findtext("parent_body") or "").strip()
            else:
                local = {f.get("name"): f for f in joint.findall("frames/PhysicalOffsetFrame")}
                parent = self.base_body(
                    (joint.findtext("socket_parent_frame") or "").strip(), local
                )
            s = self.s(parent)
            for axis in joint.iter("TransformAxis"):
                if not (axis.get("name") or "").startswith("translation"):
                    continue
                self._wrap(axis, float(np.abs(_vector(axis.find("axis"))) @ s))

    def _wrap(self, axis: ET.Element, factor: float) -> None:
        function = find_function(axis, "function", where="scale")
        if function is None or _identity(function):
            return
        if function.tag == "MultiplierFunction":
            scale = function.find("scale")
            if scale is None:
                scale = ET.SubElement(function, "scale")
                scale.text = "1"
            scale.text = repr(float(scale.text) * factor)
            return
        inner = copy.deepcopy(function)
        wrapper = ET.Element("MultiplierFunction")
        holder = ET.SubElement(wrapper, "function")
        holder.append(inner)
        ET.SubElement(wrapper, "scale").text = repr(factor)
        parent = axis if function in list(axis) else axis.find("function")
        index = list(parent).index(function)
        parent.remove(function)
        if parent is axis:  # version 4: the typed element carries the property name
            wrapper.set("name", inner.get("name", "function"))
            inner.set("name", "")
        parent.insert(index, wrapper)

    def bodies(self, *, mass_kg: float | None, preserve: bool) -> None:
        bodies = [b for b in self.model.findall("BodySet/objects/Body") if b.get("name") != GROUND]
        for body in bodies:
            s = self.s(body.get("name", ""))
            _scale_child(body, "mass_center", s)
            mass = float(body.findtext("mass") or 0.0)
            inertia = self._inertia(body)
            self._set_inertia(body, scaled_inertia(inertia, mass, s, scale_mass=not preserve))
            if not preserve:
                body.find("mass").text = repr(mass * abs(float(np.prod(s))))
        if mass_kg is None:
            return
        total = sum(float(b.findtext("mass") or 0.0) for b in bodies)
        if total <= 0:
            return
        ratio = mass_kg / total
        for body in bodies:
            if body.find("mass") is not None:
                body.find("mass").text = repr(float(body.findtext("mass")) * ratio)
            self._set_inertia(body, self._inertia(body) * ratio)

    def _inertia(self, body: ET.Element) -> np.ndarray:
        if self.version < 40000:
            keys = ("xx", "yy", "zz", "xy", "xz", "yz")
            return np.array([float(body.findtext(f"inertia_{k}") or 0.0) for k in keys])
        values = _vector(body.find("inertia"))
        return np.zeros(6) if values is None else values

    def _set_inertia(self, body: ET.Element, values: np.ndarray) -> None:
        if self.version < 40000:
            for k, v in zip(("xx", "yy", "zz", "xy", "xz", "yz"), values, strict=True):
                element = body.find(f"inertia_{k}")
                if element is not None:
                    element.text = repr(float(v))
        elif body.find("inertia") is not None:
            _set(body.find("inertia"), values)


def _identity(function: ET.Element) -> bool:
    if function.tag != "LinearFunction":
        return False
    values = _vector(function.find("coefficients"))
    return values is None or (values.shape == (2,) and values[0] == 1.0 and values[1] == 0.0)


def scale_osim_tree(
    tree: ET.ElementTree,
    version: int,
    factors: dict[str, tuple[float, float, float]],
    *,
    mass_kg: float | None,
    preserve_mass_distribution: bool = True,
) -> ET.ElementTree:
    """A scaled copy of an .osim tree (see module docstring); the input is not changed."""
    out = copy.deepcopy(tree)
    scaler = _Scaler(out, version, factors)
    if version < 40000:
        scaler.v3_joints()
    scaler.offset_frames()
    scaler.markers()
    scaler.translation_functions()
    scaler.bodies(mass_kg=mass_kg, preserve=preserve_mass_distribution)
    model = out.getroot().find("Model")
    model.set("name", f"{model.get('name', 'model')}_scaled")
    return out
