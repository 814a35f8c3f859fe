"""The verdict's row on the error bars: frames whose keypoint uncertainty is too large.

A frame's keypoint uncertainty is its largest keypoint sd in 3D, sqrt(trace) of the
keypoint's covariance (ik.h5 uncertainty/keypoints_sd_m, m per lab axis, combined). A trial
solved without error bars (ik without --uncertainty) has no such row.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from roofing_pipeline.report.marker_checks import Check
from roofing_pipeline.report.ranges import FrameRange, runs
from roofing_pipeline.report.trial_data import TrialData

if TYPE_CHECKING:
    from roofing_pipeline.report.verdict import Thresholds


def frame_keypoint_sd_m(trial: TrialData) -> tuple[np.ndarray, np.ndarray] | None:
    """((F,) each frame's largest keypoint sd in 3D (m, NaN: not solved), (F,) which
    keypoint), or None without error bars."""
    if trial.keypoints_sd_m is None:
        return None
    sd = np.sqrt(np.sum(trial.keypoints_sd_m**2, axis=2))  # (F, K)
    worst = np.fmax.reduce(sd, axis=1)  # NaN only where every keypoint is (not solved)
    which = np.argmax(np.nan_to_num(sd, nan=-1.0), axis=1)
    return worst, which


def uncertainty_check(trial: TrialData, t: Thresholds) -> Check | None:
    """Fraction of the solved frames whose keypoint uncertainty exceeds
    t.uncertain_keypoint_sd_m, against t.max_uncertain_fraction; ranges: those frames, the
    keypoint and its peak sd. None when the trial has no error bars."""
    made = frame_keypoint_sd_m(trial)
    if made is None:
        return None
    worst, which = made
    solved = np.isfinite(worst)
    above = solved & (worst > t.uncertain_keypoint_sd_m)
    value = float(above.sum() / max(int(solved.sum()), 1))
    passed = value <= t.max_uncertain_fraction
    ranges = []
    for a, b in runs(above, merge_frames=t.merge_frames):
        peak = a + int(np.nanargmax(np.where(above[a:b], worst[a:b], np.nan)))
        name = trial.keypoint_names[which[peak]]
        ranges.append(FrameRange(a, b, "", peak_m=float(worst[peak]), note=name))
    limit_mm = 1000 * t.uncertain_keypoint_sd_m
    largest = f"; largest {1000 * np.nanmax(worst):.1f} mm" if solved.any() else ""
    summary = (
        f"{int(above.sum())} of {int(solved.sum())} solved frames with a keypoint sd above "
        f"{limit_mm:g} mm ({value:.1%}, limit {t.max_uncertain_fraction:.1%}){largest}"
    )
    return Check(
        "uncertain_frames", passed, value, t.max_uncertain_fraction, "fraction", summary, (),
        tuple(ranges),
    )  # fmt: skip
