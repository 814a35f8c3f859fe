"""Model fill: gaps that neither the spline nor a rigid cluster could fill, predicted from the
solved pose.

After the IK, a marker still missing at a frame is placed where the scaled model puts it at
that frame's solved pose, provided the pose of its segment was measured: the frame is solved
without an UNDERDETERMINED, NOT_CONVERGED or HIGH_ERROR flag and at least
`min_segment_markers` other weighted markers of the marker's segment are present (with the
joint to its parent, two markers fix a segment). Model-filled samples take no part in the
IK (their error would be zero by construction) and are flagged apart from the gap fills.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.ik.core import IKProblem
from roofing_pipeline.ik.flags import FrameFlag
from roofing_pipeline.ik.track import ChunkResult
from roofing_pipeline.markers.gaps import MODEL, NONE, GapFill
from roofing_pipeline.markers.trajectories import MarkerTrajectories, finite_points

# A frame whose pose is in doubt predicts nothing.
_DOUBTFUL = (
    FrameFlag.NOT_SOLVED
    | FrameFlag.UNDERDETERMINED
    | FrameFlag.NOT_CONVERGED
    | FrameFlag.HIGH_ERROR
)
DEFAULT_MIN_SEGMENT_MARKERS = 2


@dataclass(frozen=True)
class ModelFillResult:
    """Cleaned markers with the model fills, the fills' mask and the updated gap records.

    markers: the cleaned trajectories, model-filled samples set and marked `filled`.
    model_filled: (F, markers.n_markers) bool, True where the model filled a sample.
    gaps: the cleaning's gap records; a gap the model filled completely has method "model".
    """

    markers: MarkerTrajectories
    model_filled: np.ndarray
    gaps: tuple[GapFill, ...]

    @property
    def samples(self) -> int:
        return int(self.model_filled.sum())


class ModelFiller:
    """Collects model predictions chunk by chunk for the samples cleaning left missing.

    problem: the IK problem (marker order, weights, segments); cleaned: the trajectories the
    IK solved; min_segment_markers: present weighted markers of the segment needed besides
    the missing one.
    """

    def __init__(
        self,
        problem: IKProblem,
        cleaned: MarkerTrajectories,
        *,
        min_segment_markers: int = DEFAULT_MIN_SEGMENT_MARKERS,
    ) -> None:
        self.cleaned = cleaned
        self._valid = cleaned.valid  # derived from the positions: computed once, not per chunk
        self._columns = np.array(
            [cleaned.labels.index(n) if n in cleaned.labels else -1 for n in problem.marker_names]
        )
        segments = np.array(problem.marker_segments)
        weighted = problem.weights > 0
        # (M, M): marker j is a weighted marker of marker i's segment, other than i
        self._same = (segments[:, None] == segments[None, :]) & weighted[None, :]
        np.fill_diagonal(self._same, False)
        self._min = min_segment_markers
        self._frames: list[np.ndarray] = []
        self._cols: list[np.ndarray] = []
        self._values: list[np.ndarray] = []

    def add(self, start: int, chunk: ChunkResult) -> int:
        """Predictions of a solved chunk starting at frame `start`; returns how many."""
        F = len(chunk.flags)
        has = self._columns >= 0
        present = np.zeros((F, len(self._columns)), bool)
        present[:, has] = self._valid[start : start + F][:, self._columns[has]]
        trusted = (chunk.flags.astype(np.int64) & int(_DOUBTFUL)) == 0
        # counts of a few markers: exact in floating point, and a BLAS product
        support = present.astype(float) @ self._same.T.astype(float)
        wanted = ~present & has[None, :] & trusted[:, None] & (support >= self._min)
        wanted &= finite_points(chunk.model_markers_lab_m)
        frames, markers = np.nonzero(wanted)
        self._frames.append(frames + start)
        self._cols.append(self._columns[markers])
        self._values.append(chunk.model_markers_lab_m[frames, markers])
        return len(frames)

    def result(self, gaps: tuple[GapFill, ...]) -> ModelFillResult:
        """The cleaned trajectories with every collected prediction, and the gap records."""
        m = self.cleaned
        mask = np.zeros((m.n_frames, m.n_markers), bool)
        positions, filled = m.positions_m.copy(), m.filled.copy()
        if self._frames:
            frames, cols = np.concatenate(self._frames), np.concatenate(self._cols)
            positions[frames, cols] = np.concatenate(self._values)
            mask[frames, cols] = filled[frames, cols] = True
        markers = m.replace(positions_m=positions, filled=filled)
        records = tuple(_gap_record(g, mask, m) for g in gaps)
        return ModelFillResult(markers, mask, records)


def _gap_record(gap: GapFill, mask: np.ndarray, markers: MarkerTrajectories) -> GapFill:
    """A gap left missing by cleaning, with what the model filled of it."""
    if gap.method != NONE or gap.marker not in markers.labels:
        return gap
    start = gap.start_frame - markers.first_frame
    n = int(mask[start : start + gap.length_frames, markers.index(gap.marker)].sum())
    if n == 0:
        return gap
    if n == gap.length_frames:
        detail = f"from the solved pose; cleaning: {gap.detail}"
        return dataclasses.replace(gap, method=MODEL, filled=True, detail=detail)
    detail = f"{n} of {gap.length_frames} frames from the solved pose; cleaning: {gap.detail}"
    return dataclasses.replace(gap, detail=detail)
