"""The records an OpenSim model file is read into (roofing_pipeline.osim.document)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from roofing_pipeline.errors import ModelError
from roofing_pipeline.osim.functions import Function1D

GROUND = "ground"


@dataclass(frozen=True)
class Placement:
    """A frame fixed on a body: X_body_frame = (R, p), p in metres in the body frame."""

    body: str
    R: np.ndarray
    p: np.ndarray


@dataclass(frozen=True)
class BodyRecord:
    """mass_kg; mass_center_m (3,) in the body frame; inertia (6,) kg m^2 about the mass
    centre in body axes, ordered xx yy zz xy xz yz."""

    name: str
    mass_kg: float
    mass_center_m: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class CoordinateRecord:
    """default and range in rad or m; motion_type as the file states it (v3) or None."""

    name: str
    default: float
    range: tuple[float, float]
    clamped: bool
    locked: bool
    motion_type: str | None


@dataclass(frozen=True)
class AxisRecord:
    """One transform axis: displacement `function(coordinate)` about/along `axis` (unit, in
    the parent frame F); coordinate None for a constant function."""

    name: str
    rotation: bool
    axis: np.ndarray
    coordinate: str | None
    function: Function1D


@dataclass(frozen=True)
class JointRecord:
    """A joint: parent frame F, child frame M, X_F_M = translations (in F) then rotations
    (body-fixed, in `axes` order)."""

    name: str
    type: str
    parent: Placement
    child: Placement
    coordinates: tuple[CoordinateRecord, ...]
    axes: tuple[AxisRecord, ...]


@dataclass(frozen=True)
class CouplerRecord:
    """dependent = scale_factor * function(independent) (CoordinateCouplerConstraint)."""

    name: str
    dependent: str
    independent: str
    function: Function1D


@dataclass(frozen=True)
class MarkerRecord:
    """A marker at location_m (3,) in the frame of `body`."""

    name: str
    body: str
    location_m: np.ndarray
    fixed: bool


@dataclass(frozen=True)
class OsimDocument:
    """What was read from one .osim file."""

    path: Path
    version: int
    name: str
    bodies: tuple[BodyRecord, ...]
    joints: tuple[JointRecord, ...]
    couplers: tuple[CouplerRecord, ...]
    markers: tuple[MarkerRecord, ...]

    def root_joint(self) -> JointRecord:
        """The one joint to ground, with six coordinates (the free root); ModelError else."""
        roots = [j for j in self.joints if j.parent.body == GROUND]
        if len(roots) != 1 or len(roots[0].coordinates) != 6:
            raise ModelError(
                f"{self.path}: needs exactly one joint to ground with six coordinates (the free "
                f"root); found {', '.join(j.name for j in roots) or 'none'}"
            )
        return roots[0]

    def body(self, name: str) -> BodyRecord:
        for b in self.bodies:
            if b.name == name:
                return b
        raise ModelError(f"{self.path}: no body {name!r}")
