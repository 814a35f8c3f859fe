"""Model coordinates, and how they drive the Pinocchio joints of the model's tree.

A URDF model's coordinates are its revolute joint angles, one Pinocchio joint each. An imported
OpenSim model has coordinates that drive several Pinocchio joints through functions (the walker
knee: five joints follow `knee_angle`), coordinates locked at their default value, and
coordinates coupled to others (CoordinateCouplerConstraint). The IK unknowns are the free
coordinates: neither locked nor coupled. Values are in radians (rotational) or metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from roofing_pipeline.errors import ModelError

if TYPE_CHECKING:
    from roofing_pipeline.osim.functions import Function1D


@dataclass(frozen=True)
class Coupling:
    """A dependent coordinate's value: `function` of the coordinate named `independent`."""

    independent: str
    function: Function1D


@dataclass(frozen=True)
class Coordinate:
    """One coordinate of the model (not the six of the root).

    rotational: radians when True, metres when False.
    range: (lower, upper) in the coordinate's unit; a bound of the IK when `clamped`.
    default: the value of the standing (default) pose and of a locked coordinate.
    """

    name: str
    rotational: bool
    range: tuple[float, float]
    default: float = 0.0
    clamped: bool = True
    locked: bool = False
    coupling: Coupling | None = None

    @property
    def free(self) -> bool:
        """True when the coordinate is an IK unknown."""
        return not self.locked and self.coupling is None

    @property
    def unit(self) -> str:
        return "rad" if self.rotational else "m"


@dataclass(frozen=True)
class Drive:
    """Pinocchio joint `joint_id` (1 DoF) takes `scale * function(coordinate value)`.

    coordinate: index into the model's coordinates. function None is the identity; `scale`
    is kept apart from the function so that scaled subjects share one generated residual.
    """

    joint_id: int
    coordinate: int
    function: Function1D | None = None
    scale: float = 1.0

    def key(self) -> tuple:
        """What generated code depends on (the scale is an input, not part of it)."""
        function = None if self.function is None else self.function.key()
        return (self.joint_id, self.coordinate, function)


class CoordinateMap:
    """Free coordinates -> all coordinates -> Pinocchio joint values, numerically or in CasADi.

    Built once per model from its coordinates and drives; cheap to call on (F, n) arrays.
    """

    def __init__(self, coordinates: tuple[Coordinate, ...], drives: tuple[Drive, ...]) -> None:
        self.coordinates = coordinates
        self.drives = drives
        self.names = tuple(c.name for c in coordinates)
        self.free_indices = np.array([i for i, c in enumerate(coordinates) if c.free], dtype=int)
        self._order = _dependency_order(coordinates)

    @property
    def identity(self) -> bool:
        """True when every coordinate is free and drives one joint as is (URDF models)."""
        return len(self.free_indices) == len(self.coordinates) and all(
            d.function is None and d.scale == 1.0 and d.coordinate == k
            for k, d in enumerate(self.drives)
        )

    def full(self, free_values: np.ndarray) -> np.ndarray:
        """(..., n_coordinates) values of every coordinate from (..., n_free) free values."""
        free_values = np.asarray(free_values, dtype=float)
        out = np.empty((*free_values.shape[:-1], len(self.coordinates)))
        out[..., self.free_indices] = free_values
        index = {c.name: i for i, c in enumerate(self.coordinates)}
        for i in self._order:
            c = self.coordinates[i]
            if c.locked:
                out[..., i] = c.default
            elif c.coupling is not None:
                out[..., i] = c.coupling.function.value(out[..., index[c.coupling.independent]])
        return out

    def joint_values(self, coordinate_values: np.ndarray) -> np.ndarray:
        """(..., n_drives) Pinocchio joint values (rad or m) from (..., n_coordinates) values."""
        values = np.asarray(coordinate_values, dtype=float)
        out = np.empty((*values.shape[:-1], len(self.drives)))
        for k, d in enumerate(self.drives):
            x = values[..., d.coordinate]
            out[..., k] = d.scale * (x if d.function is None else d.function.value(x))
        return out

    def full_sx(self, free_sx: Any) -> list:
        """Every coordinate as a CasADi expression of the free coordinates `free_sx` (SX)."""
        import casadi as ca

        exprs: list = [None] * len(self.coordinates)
        for k, i in enumerate(self.free_indices):
            exprs[i] = free_sx[k]
        index = {c.name: i for i, c in enumerate(self.coordinates)}
        for i in self._order:
            c = self.coordinates[i]
            if c.locked:
                exprs[i] = ca.SX(c.default)
            elif c.coupling is not None:
                exprs[i] = c.coupling.function.sx(exprs[index[c.coupling.independent]])
        return exprs

    def joint_values_sx(self, free_sx: Any, scales_sx: Any) -> list:
        """Pinocchio joint values as CasADi expressions; scales_sx: (n_drives,) drive scales."""
        coords = self.full_sx(free_sx)
        out = []
        for k, d in enumerate(self.drives):
            x = coords[d.coordinate]
            out.append(scales_sx[k] * (x if d.function is None else d.function.sx(x)))
        return out

    def key(self) -> tuple:
        """What generated code depends on: coordinate kinds and couplings, drive functions."""
        coords = tuple(
            (
                c.name,
                c.locked,
                c.default if c.locked else None,
                None if c.coupling is None else (c.coupling.independent, c.coupling.function.key()),
            )
            for c in self.coordinates
        )
        return (coords, tuple(d.key() for d in self.drives))


def _dependency_order(coordinates: tuple[Coordinate, ...]) -> list[int]:
    """Indices of locked and coupled coordinates, each after the coordinate it depends on."""
    index = {c.name: i for i, c in enumerate(coordinates)}
    done = {i for i, c in enumerate(coordinates) if c.free}
    order: list[int] = []

    def visit(i: int, chain: tuple[int, ...]) -> None:
        if i in done:
            return
        c = coordinates[i]
        if i in chain:
            names = " -> ".join(coordinates[j].name for j in (*chain, i))
            raise ModelError(f"coupled coordinates form a loop: {names}")
        if c.coupling is not None and not c.locked:
            visit(index[c.coupling.independent], (*chain, i))
        done.add(i)
        order.append(i)

    for i in range(len(coordinates)):
        visit(i, ())
    return order
