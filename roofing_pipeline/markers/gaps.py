"""Gap detection and filling: cubic spline for short gaps, rigid body for longer ones.

A gap is a run of consecutive missing frames of one marker. Gaps up to `max_gap_s` with
`min_support` recorded samples on both sides are spline-filled; others are filled from a
rigid cluster of the marker's segment when one is present (see rigid.py); the rest stay
missing. Only samples present in the input are used, never ones filled by the same call.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.markers.clusters import PLUG_IN_GAIT_CLUSTERS
from roofing_pipeline.markers.rigid import RigidFill, rigid_fill
from roofing_pipeline.markers.trajectories import MarkerTrajectories

SPLINE = "spline"
RIGID_BODY = "rigid_body"
NONE = "none"
# Set after the IK (trial.model_fill): predicted from the solved pose of the marker's segment.
MODEL = "model"
# Recorded samples taken on each side of a gap for the spline (at least min_support): a few
# are enough, more only add far-away motion (measured on the ktk tennis serve).
_SPLINE_CONTEXT = 5


@dataclass(frozen=True)
class Gap:
    """A run of missing frames of one marker: frame indices [start, start + length)."""

    marker: str
    start: int
    length: int

    @property
    def stop(self) -> int:
        return self.start + self.length


@dataclass(frozen=True)
class GapFill:
    """How one gap was handled, for the cleaning report.

    start_frame: frame number of the first missing sample as stored (first_frame + index).
    method: "spline", "rigid_body", "none", or "model" (filled after the IK from the solved
        pose); detail: cluster used or why nothing was done.
    residual_m, disagreement_m: for rigid_body, see rigid.RigidFill (None otherwise).
    """

    marker: str
    start_frame: int
    length_frames: int
    length_s: float
    method: str
    filled: bool
    detail: str = ""
    residual_m: float | None = None
    disagreement_m: float | None = None


@dataclass(frozen=True)
class FillResult:
    """Filled trajectories (with the `filled` mask set) and one record per gap."""

    markers: MarkerTrajectories
    gaps: tuple[GapFill, ...]


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index ranges of the True runs of a 1-D bool array."""
    edges = np.diff(np.concatenate([[0], np.asarray(mask, dtype=np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()
    return list(zip(starts, stops, strict=True))


def find_gaps(markers: MarkerTrajectories) -> tuple[Gap, ...]:
    """Every gap of every marker, in label order then time order."""
    missing = ~markers.valid
    return tuple(
        Gap(label, start, stop - start)
        for col, label in enumerate(markers.labels)
        for start, stop in runs(missing[:, col])
    )


def max_gap_frames(rate_hz: float, max_gap_s: float) -> int:
    """Longest gap, in frames, that `max_gap_s` allows at `rate_hz` (rounding down)."""
    return math.floor(max_gap_s * rate_hz + 1e-9)


def _spline_support(valid: np.ndarray, gap: Gap, min_support: int) -> np.ndarray | None:
    """Indices of the recorded samples around the gap, or None when a side has too few."""
    before = gap.start - np.flatnonzero(~valid[: gap.start][::-1])[:1]
    first = int(before[0]) if before.size else 0
    after = np.flatnonzero(~valid[gap.stop :])[:1]
    last = gap.stop + int(after[0]) if after.size else len(valid)
    take = max(min_support, _SPLINE_CONTEXT)
    left = np.arange(max(first, gap.start - take), gap.start)
    right = np.arange(gap.stop, min(last, gap.stop + take))
    if len(left) < min_support or len(right) < min_support:
        return None
    return np.concatenate([left, right])


def _spline(positions: np.ndarray, support: np.ndarray, gap: Gap) -> np.ndarray:
    from scipy.interpolate import CubicSpline  # a 0.3 s import: only when a gap is filled

    spline = CubicSpline(support, positions[support], axis=0)
    return spline(np.arange(gap.start, gap.stop))


def _rank(fill: RigidFill) -> tuple[int, float]:
    """Two-sided fills first, by disagreement; one-sided ones after, by reference residual."""
    if fill.disagreement_m is None:
        return 1, fill.residual_m
    return 0, fill.disagreement_m


@dataclass(frozen=True)
class _Settings:
    limit_frames: int
    min_support: int
    clusters: Mapping[str, Sequence[str]]
    max_disagreement_m: float


def _try_rigid(
    markers: MarkerTrajectories, valid: np.ndarray, col: int, gap: Gap, settings: _Settings
) -> tuple[str, RigidFill | None, str]:
    """(cluster name, fill, why not) for the best cluster of the marker that can fill the gap."""
    label = markers.labels[col]
    candidates, rejected = [], []
    for name, members in settings.clusters.items():
        if label not in members:
            continue
        cluster = [markers.labels.index(m) for m in members if m in markers.labels]
        fill = rigid_fill(markers.positions_m, valid, col, cluster, gap.start, gap.stop)
        if fill is None:
            rejected.append(f"{name}: fewer than 3 markers present")
        elif fill.disagreement_m is not None and fill.disagreement_m > settings.max_disagreement_m:
            rejected.append(f"{name}: sides disagree by {fill.disagreement_m * 1000:.0f} mm")
        else:
            candidates.append((_rank(fill), name, fill))
    if not candidates:
        return "", None, "; ".join(rejected) or "no cluster"
    _, name, fill = min(candidates, key=lambda c: c[0])
    return name, fill, ""


def _fill_one(
    markers: MarkerTrajectories, valid: np.ndarray, gap: Gap, settings: _Settings
) -> tuple[GapFill, np.ndarray | None]:
    """(record, positions for the gap frames or None) for one gap."""
    col = markers.index(gap.marker)
    short = gap.length <= settings.limit_frames
    support = _spline_support(valid[:, col], gap, settings.min_support) if short else None
    fields: dict = {"method": NONE}
    values = None
    if support is not None:
        fields["method"] = SPLINE
        values = _spline(markers.positions_m[:, col], support, gap)
    else:
        name, fill, why = _try_rigid(markers, valid, col, gap, settings)
        if fill is not None:
            values = fill.positions_m
            fields = {
                "method": RIGID_BODY,
                "detail": name if fill.disagreement_m is not None else f"{name} (one-sided)",
                "residual_m": fill.residual_m,
                "disagreement_m": fill.disagreement_m,
            }
        elif short:
            fields["detail"] = f"fewer than {settings.min_support} samples on a side; {why}"
        else:
            fields["detail"] = f"longer than the spline limit; {why}"
    record = GapFill(
        marker=gap.marker,
        start_frame=markers.first_frame + gap.start,
        length_frames=gap.length,
        length_s=gap.length / markers.rate_hz,
        filled=values is not None,
        **fields,
    )
    return record, values


def fill_gaps(
    markers: MarkerTrajectories,
    *,
    max_gap_s: float = 0.2,
    min_support: int = 3,
    clusters: Mapping[str, Sequence[str]] | None = None,
    max_disagreement_m: float = 0.05,
) -> FillResult:
    """Fill the gaps of every marker; returns new trajectories and a record per gap.

    max_gap_s: longest gap (s) filled by cubic spline; longer ones only by rigid body.
    min_support: recorded samples needed on each side of a gap for the spline.
    clusters: rigid segments, cluster name -> marker names; None uses PLUG_IN_GAIT_CLUSTERS,
        {} disables rigid-body filling. Of the clusters able to fill a gap, the one whose
        estimates from both sides agree best is used.
    max_disagreement_m: a cluster is not used when the marker positions it carries from
        the frames before and after the gap differ by more than this (m): the marker did
        not move rigidly with the cluster.
    """
    if max_gap_s < 0 or min_support < 2:
        raise ValueError("max_gap_s must be >= 0 and min_support >= 2")
    settings = _Settings(
        limit_frames=max_gap_frames(markers.rate_hz, max_gap_s),
        min_support=min_support,
        clusters=PLUG_IN_GAIT_CLUSTERS if clusters is None else clusters,
        max_disagreement_m=max_disagreement_m,
    )
    valid = markers.valid
    positions = markers.positions_m.copy()
    filled = markers.filled.copy()
    records = []
    for gap in find_gaps(markers):
        record, values = _fill_one(markers, valid, gap, settings)
        if values is not None:
            col = markers.index(gap.marker)
            positions[gap.start : gap.stop, col] = values
            filled[gap.start : gap.stop, col] = True
        records.append(record)
    return FillResult(markers.replace(positions_m=positions, filled=filled), tuple(records))


@dataclass(frozen=True)
class MarkerGaps:
    """Missing-data summary of one marker: missing frames, number of gaps, longest gap."""

    marker: str
    missing_frames: int
    n_gaps: int
    longest_gap_frames: int


def summarize_gaps(markers: MarkerTrajectories) -> tuple[MarkerGaps, ...]:
    """One MarkerGaps per marker, in label order."""
    gaps = find_gaps(markers)
    out = []
    for label in markers.labels:
        lengths = [g.length for g in gaps if g.marker == label]
        out.append(MarkerGaps(label, sum(lengths), len(lengths), max(lengths, default=0)))
    return tuple(out)
