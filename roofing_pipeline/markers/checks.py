"""Data checks on marker trajectories, reported as warnings (nothing is changed).

- jump: a marker moving more than `max_jump_m` between consecutive frames, or faster than
  `max_speed_m_s` (label swaps, ghost markers);
- sparse: a marker present in fewer than `min_presence` of the frames;
- left_right: a left/right pair (LASI/RASI, L.ASIS/R.ASIS) whose lateral order flips against
  the other pairs for a minority of frames (when the flip is not a tracked, smooth crossing),
  or whose labels trade positions between consecutive frames.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.markers.gaps import runs
from roofing_pipeline.markers.trajectories import MarkerTrajectories, finite_points

_SIDE = re.compile(r"^([LR])([._\-]?)(.+)$")
_FRAMES_SHOWN = 5


@dataclass(frozen=True)
class DataWarning:
    """One finding of the checks.

    kind: "jump", "sparse" or "left_right".
    frames: frame numbers as stored (first_frame + index) where it was seen.
    value: the measured figure (largest jump in m, presence fraction, suspect frame count).
    """

    kind: str
    markers: tuple[str, ...]
    frames: tuple[int, ...]
    value: float
    message: str


def _frames_text(frames: tuple[int, ...]) -> str:
    shown = ", ".join(str(f) for f in frames[:_FRAMES_SHOWN])
    return shown + (", ..." if len(frames) > _FRAMES_SHOWN else "")


def check_jumps(
    markers: MarkerTrajectories, *, max_jump_m: float = 0.2, max_speed_m_s: float = 20.0
) -> list[DataWarning]:
    """Markers moving more than max_jump_m (m) or faster than max_speed_m_s between frames."""
    step = np.linalg.norm(np.diff(markers.positions_m, axis=0), axis=2)  # NaN across gaps
    limit = min(max_jump_m, max_speed_m_s / markers.rate_hz)
    out = []
    for col, label in enumerate(markers.labels):
        hits = np.flatnonzero(step[:, col] > limit)
        if not hits.size:
            continue
        frames = tuple(int(markers.first_frame + i + 1) for i in hits)
        largest = float(np.max(step[hits, col]))
        jumps = f"{len(frames)} jump" + ("s" if len(frames) > 1 else "")
        out.append(
            DataWarning(
                "jump",
                (label,),
                frames,
                largest,
                f"{label}: {jumps} over {limit:.3g} m between consecutive frames "
                f"(limits {max_jump_m:g} m, {max_speed_m_s:g} m/s), largest {largest:.3f} m; "
                f"frames {_frames_text(frames)}",
            )
        )
    return out


def check_presence(markers: MarkerTrajectories, *, min_presence: float = 0.1) -> list[DataWarning]:
    """Markers present in fewer than `min_presence` (fraction) of the frames."""
    presence = markers.valid.mean(axis=0)
    return [
        DataWarning(
            "sparse",
            (label,),
            (),
            float(presence[col]),
            f"{label}: present in {presence[col]:.1%} of the frames (under {min_presence:.0%})",
        )
        for col, label in enumerate(markers.labels)
        if presence[col] < min_presence
    ]


def left_right_pairs(labels: tuple[str, ...]) -> list[tuple[str, str]]:
    """(left, right) label pairs: L<name>/R<name> with the same separator and name."""
    keyed = {}
    for label in labels:
        match = _SIDE.match(label)
        if match:
            keyed[(match.group(1), match.group(2), match.group(3))] = label
    return [
        (left, keyed[("R", sep, name)])
        for (side, sep, name), left in keyed.items()
        if side == "L" and ("R", sep, name) in keyed
    ]


def _lateral_flips(d: np.ndarray) -> np.ndarray:
    """(frames, pairs) bool: the pair's R-L direction opposes the other pairs' consensus in a
    minority of the frames where both are known. d: (frames, pairs, 3) right minus left."""
    norm = np.linalg.norm(d, axis=2, keepdims=True)
    unit = d / np.where(norm > 0, norm, np.nan)
    present = finite_points(unit)
    unit = np.where(present[..., None], unit, 0.0)
    total = unit.sum(axis=1)
    n_present = present.sum(axis=1)
    flips = np.zeros(present.shape, dtype=bool)
    for p in range(d.shape[1]):
        dot = np.einsum("fi,fi->f", unit[:, p], total - unit[:, p])
        known = present[:, p] & (n_present - present[:, p] > 0)
        flipped = known & (dot < 0)
        if flipped.sum() < known.sum() - flipped.sum():
            flips[:, p] = flipped
    return flips


def _label_swaps(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """(frames,) bool: at frame i, L and R each land near where the other was at i - 1."""
    straight = np.linalg.norm(left[1:] - left[:-1], axis=1) + np.linalg.norm(
        right[1:] - right[:-1], axis=1
    )
    crossed = np.linalg.norm(left[1:] - right[:-1], axis=1) + np.linalg.norm(
        right[1:] - left[:-1], axis=1
    )
    separation = np.linalg.norm(right[:-1] - left[:-1], axis=1)
    # The straight move must be large against the pair's separation, not noise.
    suspect = (crossed < 0.5 * straight) & (straight > 0.5 * separation)
    return np.concatenate([[False], suspect])


def _unexplained_flips(flipped: np.ndarray, tracked: np.ndarray, swaps: np.ndarray) -> np.ndarray:
    """Flipped runs that begin or end unseen (beside a gap) or abruptly (a label swap).

    Hands and feet do cross the body's midline: such a crossing is tracked frame by frame
    and changes sides smoothly, so it is not reported (the tennis serve has 40+ such frames).
    """
    keep = np.zeros_like(flipped)
    n = len(flipped)
    for start, stop in runs(flipped):
        edges = [e for e in (start, stop) if 0 < e < n]
        if any(not tracked[e - 1] or not tracked[e] or swaps[e] for e in edges):
            keep[start:stop] = True
    return keep


def check_left_right(markers: MarkerTrajectories) -> list[DataWarning]:
    """Left/right pairs whose lateral order flips unexplained or whose labels trade places."""
    pairs = left_right_pairs(markers.labels)
    if not pairs:
        return []
    d = np.stack([markers.marker(r) - markers.marker(lft) for lft, r in pairs], axis=1)
    flips = _lateral_flips(d)
    tracked = finite_points(d)
    out = []
    for p, (left, right) in enumerate(pairs):
        swaps = _label_swaps(markers.marker(left), markers.marker(right))
        flip = _unexplained_flips(flips[:, p], tracked[:, p], swaps)
        idx = np.flatnonzero(flip | swaps)
        if not idx.size:
            continue
        frames = tuple(int(markers.first_frame + i) for i in idx)
        out.append(
            DataWarning(
                "left_right",
                (left, right),
                frames,
                float(len(frames)),
                f"{left}/{right}: possible left/right swap in {len(frames)} frames "
                f"({int(flip.sum())} with the lateral order flipped against the other pairs, "
                f"{int(swaps.sum())} with labels trading places); frames {_frames_text(frames)}",
            )
        )
    return out


def check_markers(
    markers: MarkerTrajectories,
    *,
    max_jump_m: float = 0.2,
    max_speed_m_s: float = 20.0,
    min_presence: float = 0.1,
) -> tuple[DataWarning, ...]:
    """Every check above, jumps first; see the module docstring."""
    return tuple(
        check_jumps(markers, max_jump_m=max_jump_m, max_speed_m_s=max_speed_m_s)
        + check_presence(markers, min_presence=min_presence)
        + check_left_right(markers)
    )
