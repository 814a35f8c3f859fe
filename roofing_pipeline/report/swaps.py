"""Marker swaps: two labels exchanged, found where each measured marker sits at the other's
model marker.

In a frame, markers a and b are swapped when each is off its own model marker by at least
`min_error_m` and near the other's, within `ratio` of its own error: a label swap puts each
measured marker where the model has the other, whatever else the fit did. A marker the
model cannot follow lies off its model marker but not onto another's, so it is never taken for
one. Measured and model positions come from ik.h5 (markers/measured_lab_m, model_lab_m).
"""

from __future__ import annotations

import numpy as np

from roofing_pipeline.report.marker_checks import Check, mm
from roofing_pipeline.report.ranges import FrameRange, runs
from roofing_pipeline.report.trial_data import TrialData

CHUNK_FRAMES = 1000  # distances of every marker to every model marker, (chunk, M, M) at a time


def swapped_partner(
    measured_m: np.ndarray, model_m: np.ndarray, *, min_error_m: float, ratio: float
) -> np.ndarray:
    """(F, M) index of the marker each one is swapped with in each frame, -1 where none: of
    the markers b that a and b are mutually near (each measured one within `ratio` of its own
    error of the other's model marker), the nearest pair. Not simply a's nearest model marker:
    the fit drags the limbs of a swap, and another marker of the limb may come nearer."""
    F, M, _ = measured_m.shape
    partner = np.full((F, M), -1)
    for start in range(0, F, CHUNK_FRAMES):
        stop = start + CHUNK_FRAMES
        meas, model = measured_m[start:stop], model_m[start:stop]
        d = np.linalg.norm(meas[:, :, None, :] - model[:, None, :, :], axis=3)
        d = np.where(np.isfinite(d), d, np.inf)
        own = np.einsum("fii->fi", d).copy()
        seen = np.isfinite(own) & (own >= min_error_m)
        near = seen[:, :, None] & (d <= ratio * own[:, :, None])
        near[:, np.arange(M), np.arange(M)] = False
        mutual = near & near.transpose(0, 2, 1)
        score = np.where(mutual, d + d.transpose(0, 2, 1), np.inf)
        best = score.argmin(axis=2)
        found = mutual.any(axis=2)
        partner[start : start + len(meas)] = np.where(found, best, -1)
    return partner


def swap_check(trial: TrialData, t) -> Check:
    """Swaps lasting at least t.swap_frames frames fail, named by their pair and frames."""
    if trial.measured_lab_m is None or trial.model_markers_lab_m is None:
        return Check(
            "marker_swaps",
            True,
            None,
            t.swap_frames,
            "frames",
            "not checked: ik.h5 holds no marker positions (written before they were)",
        )
    partner = swapped_partner(trial.measured_lab_m, trial.model_markers_lab_m,
                              min_error_m=t.swap_min_error_m, ratio=t.swap_ratio)  # fmt: skip
    names = trial.marker_names
    ranges, longest = [], 0
    frames, at = np.nonzero(partner >= 0)
    pairs = {tuple(sorted((int(m), int(partner[f, m])))) for f, m in zip(frames, at, strict=True)}
    for a, b in sorted(pairs):
        pair = partner[:, a] == b
        for start, stop in runs(pair, merge_frames=0):
            longest = max(longest, stop - start)
            if stop - start >= t.swap_frames:
                peak = float(np.nanmax(trial.errors_m[start:stop, [a, b]]))
                ranges.append(FrameRange(start, stop, names[a], peak, f"swapped with {names[b]}"))
                ranges.append(FrameRange(start, stop, names[b], peak, f"swapped with {names[a]}"))
    markers = tuple(dict.fromkeys(r.marker for r in ranges))
    summary = (f"longest swap {longest} frames (limit: none of {t.swap_frames} frames or more; a "
               f"swap: two markers each at least {mm(t.swap_min_error_m)} off and at the "
               f"other's model marker)")  # fmt: skip
    return Check("marker_swaps", not ranges, float(longest), t.swap_frames, "frames", summary,
                 markers, tuple(ranges))  # fmt: skip
