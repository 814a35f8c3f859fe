"""Marker sets (markersets/*.toml): skin markers on model bodies, scale measurements, clusters.

Offsets are in metres, in the frame of the URDF link the marker rides on (ISB axes: X forward,
Y up, Z to the subject's right; origin at the joint centre of the link). The file format is
described in docs/markersets.md.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from roofing_pipeline.errors import MarkerSetError

if TYPE_CHECKING:
    from roofing_pipeline.model.human import HumanModel

MIN_CLUSTER_SIZE = 3
AXES = "XYZ"
# Marker classes, as OpenSim's best practice judges markers (docs/markersets.md, Marker
# classes): a bony landmark, a technical marker (cluster, wand, soft tissue, head band), a
# marker the model cannot follow (an acromion on a trunk without a shoulder girdle).
MARKER_KINDS = ("landmark", "technical", "unfollowed")
# Without a `kind`, the class follows the set's IK weights as OpenSim's setups encode trust
# (Gait2354: pelvis, heel and toe 10; clusters and sternum 1; acromia 0.5; head 0.1): at least
# this share of the set's largest weight is a landmark, at least KIND_TECHNICAL_SHARE technical.
KIND_LANDMARK_SHARE = 0.5
KIND_TECHNICAL_SHARE = 0.1


@dataclass(frozen=True)
class MarkerDef:
    """One marker: the body it rides on and its position there.

    offset_m: position in the body's frame (m). weight: IK weight (>= 0, 0 = ignored).
    placement_weight: weight in the static fit of marker placement; None = `weight`.
    anatomical: True for a landmark kept where it is by marker placement; False for a
        technical (cluster) marker that marker placement moves onto the measured data.
    kind: one of MARKER_KINDS, how the trial verdict judges it; None = from the weights
        (marker_kinds). note: why, shown in the report (e.g. what the model cannot follow).
    """

    name: str
    body: str
    offset_m: tuple[float, float, float]
    weight: float
    anatomical: bool
    placement_weight: float | None = None
    kind: str | None = None
    note: str = ""

    @property
    def static_weight(self) -> float:
        """Weight in the static fit of marker placement (OpenSim's MarkerPlacer has its own
        task weights, apart from the IK tool's); the IK weight when none is given."""
        return self.weight if self.placement_weight is None else self.placement_weight


@dataclass(frozen=True)
class ScaleMeasurement:
    """One scale factor: mean over `pairs` of (measured distance / model distance).

    segments: what takes the factor: segments of the definition (URDF models, scaled
        uniformly) or bodies (OpenSim models).
    axes: per segment, the body axes it scales ("XYZ", "XY", "Z"...; OpenSim's BodyScale);
        empty means "XYZ" for every segment.
    """

    name: str
    segments: tuple[str, ...]
    pairs: tuple[tuple[str, str], ...]
    axes: tuple[str, ...] = ()

    def axes_of(self, segment: str) -> str:
        """The axes this measurement scales on `segment`."""
        return self.axes[self.segments.index(segment)] if self.axes else AXES


@dataclass(frozen=True)
class CoordinateTask:
    """A pull of one coordinate towards a value, as OpenSim's IKCoordinateTask.

    weight: per rad^2 (or m^2) against the frame's mean weighted marker error in m^2 (OpenSim
        normalises its marker goal by the total marker weight); value None = the
        coordinate's default value.
    """

    coordinate: str
    weight: float
    value: float | None = None


@dataclass(frozen=True)
class MarkerSet:
    """Markers, scale measurements, rigid clusters and segment fallbacks.

    clusters: name -> >= 3 markers that move as one rigid body (for rigid-body gap filling).
    fallbacks: segment -> segment whose factor it takes when it has no usable measurement.
    ik_tasks / placement_tasks: coordinate tasks of the trial IK and of marker placement's
        static fit (the rest of OpenSim's IKTaskSets: the weights are the markers').
    place_unweighted_on_settled_pose: the placed markers of placement weight 0 are placed
        on the static pose the fit settles on once the others are placed, not on its first
        solve (OpenSim's MarkerPlacer places every marker on that one; False keeps it so).
    source: the file it was read from (not compared: two sets with equal content are equal).
    Construction checks the content (MarkerSetError): unique names, finite offsets, weights
    >= 0, pairs and clusters naming known markers, no segment in two measurements, no loop in
    the fallbacks.
    """

    name: str
    markers: tuple[MarkerDef, ...]
    measurements: tuple[ScaleMeasurement, ...]
    clusters: dict[str, tuple[str, ...]]
    fallbacks: dict[str, str]
    source: Path | None = field(default=None, compare=False)
    ik_tasks: tuple[CoordinateTask, ...] = ()
    placement_tasks: tuple[CoordinateTask, ...] = ()
    place_unweighted_on_settled_pose: bool = False

    def __post_init__(self) -> None:
        _check_content(self)
        # name -> marker, for marker(); not a field (frozen: set through object)
        object.__setattr__(self, "_by_name", {m.name: m for m in self.markers})

    @property
    def names(self) -> tuple[str, ...]:
        """Marker names in file order."""
        return tuple(m.name for m in self.markers)

    def marker(self, name: str) -> MarkerDef:
        """The marker called `name`; MarkerSetError naming it when absent."""
        found = self._by_name.get(name)
        if found is None:
            raise MarkerSetError(f"{_where(self)}: no marker {name!r}")
        return found

    def with_markers(self, markers: Iterable[MarkerDef]) -> MarkerSet:
        """A new set with these markers (e.g. scaled or placed offsets), same measurements."""
        return _replace(self, markers=tuple(markers))

    def subset(self, names: Iterable[str]) -> MarkerSet:
        """The markers named (kept in set order); pairs and clusters losing markers are pruned.

        A measurement keeps the pairs whose two markers remain and is dropped with none left;
        a cluster keeps its remaining members and is dropped below 3. Unknown names raise.
        """
        wanted = set(names)
        for name in sorted(wanted - set(self.names)):
            raise MarkerSetError(f"{_where(self)}: subset names unknown marker {name!r}")
        measurements = []
        for ms in self.measurements:
            pairs = tuple(p for p in ms.pairs if p[0] in wanted and p[1] in wanted)
            if pairs:
                measurements.append(dataclasses.replace(ms, pairs=pairs))
        clusters = {}
        for key, members in self.clusters.items():
            kept = tuple(m for m in members if m in wanted)
            if len(kept) >= MIN_CLUSTER_SIZE:
                clusters[key] = kept
        markers = tuple(m for m in self.markers if m.name in wanted)
        return _replace(self, markers=markers, measurements=tuple(measurements), clusters=clusters)


def marker_kinds(markerset: MarkerSet) -> dict[str, str]:
    """Each IK-weighted marker's class (MARKER_KINDS): its own `kind`, else from the weights as
    OpenSim's setups encode trust: anatomical or >= KIND_LANDMARK_SHARE of the set's largest
    IK weight a landmark, >= KIND_TECHNICAL_SHARE technical, below that unfollowed."""
    top = max((m.weight for m in markerset.markers), default=0.0)
    kinds = {}
    for m in markerset.markers:
        if m.weight <= 0.0:
            continue
        if m.kind is not None:
            kinds[m.name] = m.kind
        elif m.anatomical or m.weight >= KIND_LANDMARK_SHARE * top:
            kinds[m.name] = "landmark"
        elif m.weight >= KIND_TECHNICAL_SHARE * top:
            kinds[m.name] = "technical"
        else:
            kinds[m.name] = "unfollowed"
    return kinds


def _replace(ms: MarkerSet, **changes) -> MarkerSet:
    """dataclasses.replace with the dict fields copied, so the new set shares no dict."""
    changes = {"clusters": dict(ms.clusters), "fallbacks": dict(ms.fallbacks), **changes}
    return dataclasses.replace(ms, **changes)


def _where(ms: MarkerSet) -> str:
    return str(ms.source) if ms.source is not None else f"marker set {ms.name!r}"


def _check_content(ms: MarkerSet) -> None:
    where, known = _where(ms), set()
    for m in ms.markers:
        if m.name in known:
            raise MarkerSetError(f"{where}: marker {m.name!r} is defined twice")
        known.add(m.name)
        if len(m.offset_m) != 3 or not all(math.isfinite(v) for v in m.offset_m):
            raise MarkerSetError(f"{where}: marker {m.name!r}: offset_m must be 3 finite numbers")
        if not (math.isfinite(m.weight) and m.weight >= 0.0):
            raise MarkerSetError(f"{where}: marker {m.name!r}: weight must be finite and >= 0")
        if m.kind is not None and m.kind not in MARKER_KINDS:
            raise MarkerSetError(
                f"{where}: marker {m.name!r}: kind {m.kind!r} is not one of "
                f"{', '.join(MARKER_KINDS)}"
            )
        if not (math.isfinite(m.static_weight) and m.static_weight >= 0.0):
            raise MarkerSetError(
                f"{where}: marker {m.name!r}: placement_weight must be finite and >= 0"
            )
    owner: dict[tuple[str, str], str] = {}
    for meas in ms.measurements:
        label = f"{where}: measurement {meas.name!r}"
        if not meas.pairs or not meas.segments:
            raise MarkerSetError(f"{label} needs at least one pair and one segment")
        if meas.axes and len(meas.axes) != len(meas.segments):
            raise MarkerSetError(f"{label}: axes must give one entry per segment")
        for axes in meas.axes:
            if not axes or any(a not in AXES for a in axes) or len(set(axes)) != len(axes):
                raise MarkerSetError(f"{label}: axes {axes!r} must be letters of XYZ")
        for a, b in meas.pairs:
            for marker in (a, b):
                if marker not in known:
                    raise MarkerSetError(f"{label} pairs unknown marker {marker!r}")
            if a == b:
                raise MarkerSetError(f"{label} pairs marker {a!r} with itself")
        for segment in meas.segments:
            for axis in meas.axes_of(segment):
                if (segment, axis) in owner:
                    other = owner[(segment, axis)]
                    raise MarkerSetError(f"{label}: segment {segment!r} is also in {other!r}")
                owner[(segment, axis)] = meas.name
    for key, members in ms.clusters.items():
        if len(set(members)) < MIN_CLUSTER_SIZE or len(set(members)) != len(members):
            raise MarkerSetError(f"{where}: cluster {key!r} needs >= 3 different markers")
        for marker in members:
            if marker not in known:
                raise MarkerSetError(f"{where}: cluster {key!r} names unknown marker {marker!r}")
    for segment in ms.fallbacks:
        chain = [segment]
        while chain[-1] in ms.fallbacks:
            chain.append(ms.fallbacks[chain[-1]])
            if chain[-1] in chain[:-1]:
                raise MarkerSetError(f"{where}: fallbacks loop: {' -> '.join(chain)}")


def check_against_model(markerset: MarkerSet, model: HumanModel) -> None:
    """MarkerSetError when a marker's body or a measurement/fallback segment is not in `model`."""
    where, lacks = _where(markerset), f"which model {model.definition.name} lacks"
    for m in markerset.markers:
        if not model.model.existBodyName(m.body):
            raise MarkerSetError(f"{where}: marker {m.name!r} names body {m.body!r}, {lacks}")
    if model.definition.kind == "osim":
        _check_bodies(markerset, model, where, lacks)
        return
    segments = model.definition.segments
    for meas in markerset.measurements:
        if any(a != AXES for a in meas.axes):
            raise MarkerSetError(
                f"{where}: measurement {meas.name!r}: model {model.definition.name} scales "
                "segments uniformly (axes must be XYZ)"
            )
    for meas in markerset.measurements:
        for segment in meas.segments:
            if segment not in segments:
                raise MarkerSetError(
                    f"{where}: measurement {meas.name!r} names segment {segment!r}, {lacks}"
                )
    for pair in markerset.fallbacks.items():
        for segment in pair:
            if segment not in segments:
                raise MarkerSetError(f"{where}: fallbacks name segment {segment!r}, {lacks}")


def _check_bodies(markerset: MarkerSet, model: HumanModel, where: str, lacks: str) -> None:
    """Measurements of an OpenSim model scale bodies; fallbacks are not used there."""
    for meas in markerset.measurements:
        for body in meas.segments:
            if not model.model.existBodyName(body):
                raise MarkerSetError(
                    f"{where}: measurement {meas.name!r} names body {body!r}, {lacks}"
                )
    if markerset.fallbacks:
        raise MarkerSetError(f"{where}: [fallbacks] is for URDF models; OpenSim models keep 1.0")
