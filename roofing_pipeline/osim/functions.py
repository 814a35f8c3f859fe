"""OpenSim's functions of one coordinate, evaluated exactly as OpenSim 4 does, in NumPy and CasADi.

Supported elements: Constant, LinearFunction, PolynomialFunction, PiecewiseLinearFunction,
SimmSpline, NaturalCubicSpline (OpenSim 4 reads it as SimmSpline), GCVSpline (error_variance 0)
and MultiplierFunction around any of them. Every type but MultiplierFunction becomes one
`PiecewisePolynomial`. Conventions (x is the coordinate, rad or m):
- Polynomial coefficients are listed highest power first; LinearFunction is (slope, intercept).
- SimmSpline / PiecewiseLinearFunction continue linearly outside the data with the end slopes.
- GCVSpline of half order m continues with the degree m-1 polynomial it joins at the end knots.
- At a breakpoint the piece on its right applies, as Woltring's SPLDER does (the other types are
  continuous in value and slope there, except PiecewiseLinear's slope, where OpenSim's binary
  search may take either side).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np
from numpy.typing import ArrayLike

from roofing_pipeline.errors import ModelError
from roofing_pipeline.osim import splines

if TYPE_CHECKING:
    import casadi as ca


class Function1D(Protocol):
    """What every parsed function provides."""

    def value(self, x: ArrayLike) -> np.ndarray: ...
    def derivative(self, x: ArrayLike) -> np.ndarray: ...
    def sx(self, x: ca.SX) -> ca.SX: ...
    def is_constant(self) -> bool: ...
    def key(self) -> tuple: ...


def _horner(coefficients: tuple[float, ...], dx):
    """sum_k c[k] dx^k for NumPy arrays or CasADi SX alike."""
    result = coefficients[-1] + 0.0 * dx
    for c in reversed(coefficients[:-1]):
        result = result * dx + c
    return result


def _derived(coefficients: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(k * c for k, c in enumerate(coefficients) if k > 0) or (0.0,)


def _trimmed(coefficients) -> tuple[float, ...]:
    """Ascending coefficients as floats, without zero highest powers (keeps the key canonical)."""
    values = [float(c) + 0.0 for c in coefficients]  # + 0.0 turns -0.0 into 0.0
    while len(values) > 1 and values[-1] == 0.0:
        values.pop()
    return tuple(values)


@dataclass(frozen=True)
class PiecewisePolynomial:
    """Polynomials between sorted breakpoints b[0] < ... < b[n-1].

    `pieces` has n + 1 entries of ascending coefficients: piece 0 applies for x < b[0], in powers
    of (x - b[0]); piece k (1 <= k < n) on [b[k-1], b[k]) in powers of (x - b[k-1]); piece n for
    x >= b[n-1], in powers of (x - b[n-1]). Without breakpoints the single piece is in powers of x.
    """

    breakpoints: tuple[float, ...]
    pieces: tuple[tuple[float, ...], ...]

    def _anchors(self) -> np.ndarray:
        b = self.breakpoints
        return np.array((b[0], *b) if b else (0.0,))

    def _evaluate(self, x: ArrayLike, pieces: tuple[tuple[float, ...], ...]) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        index = np.searchsorted(np.array(self.breakpoints), x, side="right")
        dx = x - self._anchors()[index]
        width = max(len(p) for p in pieces)
        table = np.array([p + (0.0,) * (width - len(p)) for p in pieces])
        result = table[index, width - 1]
        for k in range(width - 2, -1, -1):
            result = result * dx + table[index, k]
        return np.asarray(result, dtype=float)

    def value(self, x: ArrayLike) -> np.ndarray:
        return self._evaluate(x, self.pieces)

    def derivative(self, x: ArrayLike) -> np.ndarray:
        return self._evaluate(x, tuple(_derived(p) for p in self.pieces))

    def sx(self, x: ca.SX) -> ca.SX:
        import casadi as ca

        anchors = self._anchors()
        expression = _horner(self.pieces[-1], x - anchors[-1])
        for k in range(len(self.breakpoints) - 1, -1, -1):
            expression = ca.if_else(
                x < self.breakpoints[k], _horner(self.pieces[k], x - anchors[k]), expression
            )
        return expression

    def is_constant(self) -> bool:
        return all(len(p) == 1 for p in self.pieces) and len(set(self.pieces)) == 1

    def key(self) -> tuple:
        return ("piecewise_polynomial", self.breakpoints, self.pieces)


def piecewise(breakpoints, pieces) -> PiecewisePolynomial:
    """A canonical PiecewisePolynomial: pieces trimmed, a function flat everywhere collapsed."""
    trimmed = tuple(_trimmed(p) for p in pieces)
    if all(len(p) == 1 for p in trimmed) and len(set(trimmed)) == 1:
        return PiecewisePolynomial((), trimmed[:1])
    return PiecewisePolynomial(tuple(float(b) for b in breakpoints), trimmed)


def constant(value: float) -> PiecewisePolynomial:
    """y = value."""
    return piecewise((), ((value,),))


def linear(slope: float, intercept: float) -> PiecewisePolynomial:
    """y = slope * x + intercept."""
    return piecewise((), ((intercept, slope),))


@dataclass(frozen=True)
class Multiplier:
    """OpenSim's MultiplierFunction: y = scale * inner(x)."""

    scale: float
    inner: Function1D

    def value(self, x: ArrayLike) -> np.ndarray:
        return self.scale * self.inner.value(x)

    def derivative(self, x: ArrayLike) -> np.ndarray:
        return self.scale * self.inner.derivative(x)

    def sx(self, x: ca.SX) -> ca.SX:
        return self.scale * self.inner.sx(x)

    def is_constant(self) -> bool:
        return self.scale == 0.0 or self.inner.is_constant()

    def key(self) -> tuple:
        return ("multiplier", self.scale + 0.0, self.inner.key())


@dataclass(frozen=True)
class Composed:
    """x -> outer(inner(x))."""

    outer: Function1D
    inner: Function1D

    def value(self, x: ArrayLike) -> np.ndarray:
        return self.outer.value(self.inner.value(x))

    def derivative(self, x: ArrayLike) -> np.ndarray:
        return self.outer.derivative(self.inner.value(x)) * self.inner.derivative(x)

    def sx(self, x: ca.SX) -> ca.SX:
        return self.outer.sx(self.inner.sx(x))

    def is_constant(self) -> bool:
        return self.outer.is_constant() or self.inner.is_constant()

    def key(self) -> tuple:
        return ("composed", self.outer.key(), self.inner.key())


def compose(outer: Function1D, inner: Function1D) -> Function1D:
    """x -> outer(inner(x)); value, derivative (chain rule), sx and key consistent."""
    return Composed(outer, inner)


def split_multiplier(function: Function1D) -> tuple[float, Function1D]:
    """(scale, inner) of a top-level MultiplierFunction (nested ones multiply), else (1.0, f)."""
    scale = 1.0
    while isinstance(function, Multiplier):
        scale *= function.scale
        function = function.inner
    return scale, function


# ---------------------------------------------------------------------------------------------
# XML


def _elements(parent: ET.Element) -> list[ET.Element]:
    return [child for child in parent if isinstance(child.tag, str)]  # skips comments


def find_function(parent: ET.Element, property_name: str, *, where: str) -> ET.Element | None:
    """The typed function element of property `property_name` under `parent`, or None if absent.

    Version 4 names the typed element after the property (<SimmSpline name="function">);
    version 3, and object-pointer properties in both versions, wrap it (<function><SimmSpline>).
    """
    for child in _elements(parent):
        if child.get("name") == property_name and child.tag != property_name:
            return child
    wrapper = parent.find(property_name)
    if wrapper is None:
        return None
    inside = _elements(wrapper)
    if len(inside) > 1:
        tags = ", ".join(child.tag for child in inside)
        raise ModelError(f"{where}: <{property_name}> holds several functions ({tags})")
    return inside[0] if inside else None


def _numbers(element: ET.Element, field: str, *, where: str) -> np.ndarray | None:
    """The whitespace-separated numbers of child <field>, None when the child is absent."""
    child = element.find(field)
    if child is None:
        return None
    words = (child.text or "").split()
    try:
        values = np.array([float(word) for word in words], dtype=float)
    except ValueError:
        raise ModelError(
            f"{where}: {element.tag} <{field}> is not a list of numbers: {' '.join(words)!r}"
        ) from None
    if not np.all(np.isfinite(values)):
        raise ModelError(f"{where}: {element.tag} <{field}> holds a non-finite number")
    return values


def _scalar(element: ET.Element, field: str, default: float, *, where: str) -> float:
    values = _numbers(element, field, where=where)
    if values is None:
        return default
    if len(values) != 1:
        raise ModelError(f"{where}: {element.tag} <{field}> needs one number, got {len(values)}")
    return float(values[0])


def _points(element: ET.Element, minimum: int, *, where: str) -> tuple[np.ndarray, np.ndarray]:
    """The (x, y) data of a spline-like element, checked: same length, enough, increasing x."""
    x = _numbers(element, "x", where=where)
    y = _numbers(element, "y", where=where)
    x = np.zeros(0) if x is None else x
    y = np.zeros(0) if y is None else y
    tag = element.tag
    if len(x) != len(y):
        raise ModelError(f"{where}: {tag} has {len(x)} x values but {len(y)} y values")
    if len(x) < minimum:
        raise ModelError(f"{where}: {tag} needs at least {minimum} points, got {len(x)}")
    if np.any(np.diff(x) <= 0.0):
        raise ModelError(f"{where}: {tag} x values are not strictly increasing")
    return x, y


def _from_pieces(x: np.ndarray, pieces: splines.Pieces) -> PiecewisePolynomial:
    interior, left, right = pieces
    return piecewise(x, (left, *interior, right))


def _polynomial(element: ET.Element, *, where: str) -> PiecewisePolynomial:
    coefficients = _numbers(element, "coefficients", where=where)
    if coefficients is None:  # OpenSim's default is the constant 1
        coefficients = np.ones(1)
    if len(coefficients) == 0:
        raise ModelError(f"{where}: PolynomialFunction has no coefficients")
    return piecewise((), (coefficients[::-1],))  # XML lists the highest power first


def _linear(element: ET.Element, *, where: str) -> PiecewisePolynomial:
    coefficients = _numbers(element, "coefficients", where=where)
    if coefficients is None:  # OpenSim's default is the identity
        coefficients = np.array([1.0, 0.0])
    if len(coefficients) != 2:
        raise ModelError(
            f"{where}: LinearFunction needs 2 coefficients (slope intercept), "
            f"got {len(coefficients)}"
        )
    return linear(float(coefficients[0]), float(coefficients[1]))


def _gcv_spline(element: ET.Element, *, where: str) -> PiecewisePolynomial:
    half_order_value = _scalar(element, "half_order", 0.0, where=where)
    half_order = int(half_order_value)
    if half_order != half_order_value or half_order < 1:
        raise ModelError(
            f"{where}: GCVSpline <half_order> must be an integer >= 1, got {half_order_value:g}"
        )
    error_variance = _scalar(element, "error_variance", 0.0, where=where)
    if error_variance != 0.0:
        # Non-zero variance makes GCVSPL search a smoothing parameter; only interpolation is
        # reproduced here. (OpenSim 4 ignores <weights> and recomputes <coefficients>.)
        raise ModelError(
            f"{where}: GCVSpline with error_variance {error_variance:g} (smoothing) is not "
            "supported, only error_variance 0"
        )
    x, y = _points(element, 2 * half_order, where=where)
    return _from_pieces(x, splines.natural_spline_pieces(x, y, half_order=half_order))


def _multiplier(element: ET.Element, *, where: str) -> Multiplier:
    scale = _scalar(element, "scale", 1.0, where=where)
    inner_where = f"{where} (in MultiplierFunction)"
    inner = find_function(element, "function", where=inner_where)
    if inner is None:
        raise ModelError(f"{where}: MultiplierFunction has no inner <function>")
    return Multiplier(scale, parse_function(inner, where=inner_where))


def parse_function(element: ET.Element, *, where: str) -> Function1D:
    """The function of one typed element (<SimmSpline ...>, <Constant ...>, ...).

    `where` locates the element for error messages, e.g. "model.osim: joint knee_r rotation2".
    Raises ModelError for an unsupported type or malformed content.
    """
    tag = element.tag
    if tag == "Constant":
        return constant(_scalar(element, "value", 0.0, where=where))
    if tag == "LinearFunction":
        return _linear(element, where=where)
    if tag == "PolynomialFunction":
        return _polynomial(element, where=where)
    if tag == "PiecewiseLinearFunction":
        x, y = _points(element, 2, where=where)
        return _from_pieces(x, splines.piecewise_linear_pieces(x, y))
    if tag in ("SimmSpline", "NaturalCubicSpline", "natCubicSpline"):
        x, y = _points(element, 2, where=where)
        return _from_pieces(x, splines.simm_spline_pieces(x, y))
    if tag == "GCVSpline":
        return _gcv_spline(element, where=where)
    if tag == "MultiplierFunction":
        return _multiplier(element, where=where)
    raise ModelError(f"{where}: unsupported function type {tag}")


__all__ = [
    "Composed",
    "Function1D",
    "Multiplier",
    "PiecewisePolynomial",
    "compose",
    "constant",
    "find_function",
    "linear",
    "parse_function",
    "piecewise",
    "split_multiplier",
]
