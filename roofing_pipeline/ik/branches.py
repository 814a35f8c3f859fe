"""Equivalent Euler branches of three-rotation joints, and the canonical one.

A joint of three rotations about mutually orthogonal axes, R = R1(a) R2(b) R3(c), gives the
same rotation with (a + pi, pi - b, c + pi): R1(pi) R2(pi - b) R3(pi) = R2(b) because two
half-turns about orthogonal axes make a half-turn about the third. A cold start from the
default pose near b = +-90 deg (arms hanging: OpenSim's arm_add default is -82 deg) can land in
either branch; the frames after it follow it. Cold-start solutions are therefore put in the
branch that lies within the coordinates' ranges, with |b| <= 90 deg, as OpenSim's IK tool,
which starts from the default pose and tracks continuously, reports them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the tracker (in worker processes) needs only canonical_branch
    from roofing_pipeline.model.human import HumanModel


def euler_triples(human: HumanModel) -> tuple[tuple[int, int, int], ...]:
    """(i, j, k) free-coordinate indices of chains of three revolute joints with identity
    placements between them, orthogonal axes, each driven as is by its own free coordinate."""
    from roofing_pipeline.model.kinematics import is_prismatic, joint_axis

    model, cmap = human.model, human.coordinate_map
    free = {int(c): k for k, c in enumerate(cmap.free_indices)}
    drive = {d.joint_id: d for d in human.drives}
    uses = np.bincount([d.coordinate for d in human.drives], minlength=len(human.coordinates))
    out = []
    for j in range(2, model.njoints - 2):
        chain = (j, j + 1, j + 2)
        if model.parents[j + 1] != j or model.parents[j + 2] != j + 1:
            continue
        if any(is_prismatic(model, i) for i in chain):
            continue
        if not all(model.jointPlacements[i].isIdentity(1e-12) for i in chain[1:]):
            continue
        axes = np.array([joint_axis(model, i) for i in chain])
        if not np.allclose(axes @ axes.T, np.eye(3), atol=1e-9):
            continue
        ds = [drive[i] for i in chain]
        if any(d.function is not None or d.scale != 1.0 for d in ds):
            continue
        coords = [d.coordinate for d in ds]
        if len(set(coords)) != 3 or any(c not in free or uses[c] != 1 for c in coords):
            continue
        out.append(tuple(free[c] for c in coords))
    return tuple(out)


def _wrap(angle: float) -> float:
    return float((angle + np.pi) % (2 * np.pi) - np.pi)


def canonical_branch(
    coordinates: np.ndarray,
    triples: tuple[tuple[int, int, int], ...],
    lower: np.ndarray,
    upper: np.ndarray,
) -> np.ndarray:
    """A copy of `coordinates` (free, rad) with each triple in its canonical branch: within
    [lower, upper] (the coordinates' ranges) first, then the smaller |b|."""
    out = coordinates.copy()
    for i, j, k in triples:
        a, b, c = out[i], out[j], out[k]
        options = [
            (_wrap(a), _wrap(b), _wrap(c)),
            (_wrap(a + np.pi), _wrap(np.pi - b), _wrap(c + np.pi)),
        ]

        def score(option, idx=(i, j, k)):
            inside = all(
                lower[n] - 1e-9 <= v <= upper[n] + 1e-9 for n, v in zip(idx, option, strict=True)
            )
            return (not inside, abs(option[1]))

        current = (a, b, c)
        best = min(options, key=score)
        if score(best) < score(current):
            out[i], out[j], out[k] = best
    return out
