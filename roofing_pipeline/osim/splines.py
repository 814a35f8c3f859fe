"""Piecewise-polynomial coefficients of OpenSim's spline types, computed as OpenSim does.

Every builder returns `(interior, left, right)`: `interior[i]` holds the ascending-power
coefficients of the piece on [x[i], x[i+1]) in powers of (x - x[i]); `left` is the polynomial used
below x[0], in powers of (x - x[0]); `right` the one used from x[-1] on, in powers of (x - x[-1]).
The x values must be strictly increasing (the caller checks).
"""

from __future__ import annotations

from math import factorial

import numpy as np

# OpenSim's SimmMacros.h floors every knot spacing of SimmSpline and PiecewiseLinearFunction at
# this value before dividing by it; we do the same so that nearly coincident knots agree too.
OPENSIM_TINY_NUMBER = 1e-7

Pieces = tuple[np.ndarray, np.ndarray, np.ndarray]


def _spacing(x: np.ndarray, i: int, j: int) -> float:
    return max(OPENSIM_TINY_NUMBER, float(x[j] - x[i]))


def piecewise_linear_pieces(x: np.ndarray, y: np.ndarray) -> Pieces:
    """PiecewiseLinearFunction: chords between points, end chords' slopes extrapolate linearly."""
    h = np.maximum(OPENSIM_TINY_NUMBER, np.diff(x))
    slope = np.diff(y) / h
    interior = np.column_stack([y[:-1], slope])
    return interior, np.array([y[0], slope[0]]), np.array([y[-1], slope[-1]])


def simm_spline_pieces(x: np.ndarray, y: np.ndarray) -> Pieces:
    """SimmSpline (and the old NaturalCubicSpline, an alias of it in OpenSim 4).

    Interpolating cubic whose end conditions match the third derivative at each end to the one of
    the cubic through the four end points (Forsythe, Malcolm & Moler); 3 points give one parabola,
    2 points a line. Outside [x[0], x[-1]] it continues linearly with the end slope.
    """
    n = len(x)
    if n == 2:
        slope = (y[1] - y[0]) / _spacing(x, 0, 1)
        line = np.array([y[0], slope])
        return line[None, :], line, np.array([y[1], slope])
    h = np.array([_spacing(x, i, i + 1) for i in range(n - 1)])
    chord = np.diff(y) / h
    jump = np.diff(chord)  # n - 2 changes of chord slope
    # Unknowns s[i] = S''(x[i]) / 6; interior rows are the usual C2 conditions.
    A = np.zeros((n, n))
    rhs = np.zeros(n)
    for i in range(1, n - 1):
        A[i, i - 1 : i + 2] = (h[i - 1], 2.0 * (h[i - 1] + h[i]), h[i])
        rhs[i] = jump[i - 1]
    A[0, :2] = (-h[0], h[0])
    A[-1, -2:] = (h[-1], -h[-1])
    if n > 3:
        third_left = jump[1] / _spacing(x, 1, 3) - jump[0] / _spacing(x, 0, 2)
        third_right = jump[-1] / _spacing(x, n - 3, n - 1) - jump[-2] / _spacing(x, n - 4, n - 2)
        rhs[0] = third_left * h[0] ** 2 / _spacing(x, 0, 3)
        rhs[-1] = -third_right * h[-1] ** 2 / _spacing(x, n - 4, n - 1)
    s = np.linalg.solve(A, rhs)
    b = chord - h * (s[1:] + 2.0 * s[:-1])
    d = np.diff(s) / h
    interior = np.column_stack([y[:-1], b, 3.0 * s[:-1], d])
    b_end = chord[-1] + h[-1] * (s[-2] + 2.0 * s[-1])
    return interior, np.array([y[0], b[0]]), np.array([y[-1], b_end])


def natural_spline_pieces(x: np.ndarray, y: np.ndarray, *, half_order: int) -> Pieces:
    """GCVSpline with error_variance 0: the natural interpolating spline of degree 2m - 1.

    m = half_order. The pieces join with continuous derivatives up to order 2m - 2; derivatives of
    orders m .. 2m - 2 vanish at both ends, so outside the data the spline is the polynomial of
    degree m - 1 it joins there (constant for m = 1, linear for m = 2, quadratic for m = 3).
    Needs len(x) >= 2m, as Woltring's GCVSPL does.
    """
    m = half_order
    n_pieces = len(x) - 1
    order = 2 * m
    h = np.diff(x)
    # Unknowns: per piece, ascending coefficients in t = (x - x[i]) / h[i], t in [0, 1].
    A = np.zeros((order * n_pieces, order * n_pieces))
    rhs = np.zeros(order * n_pieces)
    row = 0

    def at_one(r: int) -> np.ndarray:  # d^r/dt^r of t^k at t = 1, k = 0 .. order-1
        return np.array([factorial(k) / factorial(k - r) if k >= r else 0.0 for k in range(order)])

    for i in range(n_pieces):
        cols = slice(order * i, order * (i + 1))
        A[row, order * i] = 1.0
        rhs[row] = y[i]
        A[row + 1, cols] = at_one(0)
        rhs[row + 1] = y[i + 1]
        row += 2
    for i in range(1, n_pieces):  # continuity of derivatives 1 .. 2m-2 at x[i]
        for r in range(1, order - 1):
            A[row, order * (i - 1) : order * i] = at_one(r)
            A[row, order * i + r] = -factorial(r) * (h[i - 1] / h[i]) ** r
            row += 1
    for r in range(m, order - 1):  # natural end conditions
        A[row, r] = factorial(r)
        A[row + 1, order * (n_pieces - 1) : order * n_pieces] = at_one(r)
        row += 2
    # Continuity rows carry (h[i-1]/h[i])**r up to r = 2m-2; equilibrating the rows keeps the
    # pivoting sound when neighbouring spacings differ (10x better coefficients on clustered knots).
    row_scale = np.abs(A).max(axis=1)
    t_coefficients = np.linalg.solve(A / row_scale[:, None], rhs / row_scale)
    t_coefficients = t_coefficients.reshape(n_pieces, order)
    interior = t_coefficients / h[:, None] ** np.arange(order)
    last = t_coefficients[-1]
    right = np.array([at_one(r) @ last / factorial(r) / h[-1] ** r for r in range(m)])
    return interior, interior[0, :m].copy(), right
