"""The verdict of a trial: its markers judged by class, swaps, gaps and flagged frames.

As OpenSim's best practice judges a solved trial (docs/report.md, Verdict): bony landmarks
tightly, technical markers (clusters, wands, soft tissue) loosely, markers the model cannot
follow (the set's `unfollowed`: an acromion on a trunk without a shoulder girdle) not at all
but shown with the reason; each marker against what the model reached on the static (the
subject's static fit after placement), and the static fit itself as OpenSim judges a scaling.
A failing check names what is responsible: the markers and the frame ranges.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.report.marker_checks import (
    Check,
    MarkerJudgement,
    gross_error_check,
    judge_markers,
    landmark_rms_check,
    marker_rms_check,
    ranked_markers,
    static_fit_check,
)
from roofing_pipeline.report.ranges import FrameRange, runs
from roofing_pipeline.report.swaps import swap_check
from roofing_pipeline.report.trial_data import TrialData
from roofing_pipeline.report.uncertainty_check import uncertainty_check

__all__ = ["Check", "MarkerJudgement", "Thresholds", "Verdict", "evaluate", "verdict_dict"]

VERDICT_FORMAT = "roofing-pipeline trial verdict"
VERDICT_VERSION = 2


@dataclass(frozen=True)
class Thresholds:
    """Limits of a passing trial; every default of the verdict lives here (m, fractions).

    OpenSim's guidelines are a marker RMS under 2 cm and maxima under 2-4 cm for IK, and bony
    landmarks under 1 cm RMS and 2 cm at most for a scaling's static. On real trials with soft
    tissue and full-body models they hold for none of OpenSim's own examples as a whole set
    (Gait2354's acromia sit 62-78 mm off in OpenSim), so the IK limits apply by class and were
    set on real trials with a margin (docs/report.md: the figures behind them):

    landmark_rms_m: mean over frames of the landmarks' per-frame RMS (real trials 6-21 mm;
        a swap, a wrong static or another subject's trial 30-69 mm).
    marker_rms_m: each landmark's and technical marker's RMS beyond its static residual
        (real trials: at most 37 mm; the faults' worst markers 136-306 mm).
    gross_error_m, max_gross_fraction: a landmark or technical marker this far off is a swap,
        a mislabel or a marker off its place; at most this fraction of frames may hold one
        (real trials 0-0.5 %; the faults 32-100 %).
    swap_min_error_m, swap_ratio, swap_frames: two markers each at least this far off their
        own model marker and within `swap_ratio` of that of the other's are swapped; a swap of
        `swap_frames` frames or more fails (real trials: 1 frame at most; the swaps 98-323).
    static_rms_m, static_max_m: the fixed landmarks' static fit after placement (OpenSim).
    max_unfilled_gaps: gaps of marker-set markers that cleaning left missing.
    max_flagged_fraction: fraction of frames carrying any of `flags`.
    flags: FrameFlag names that count as flagged (HIGH_ERROR, a marker beyond 4 cm, the class
        checks replace; FILLED_MARKERS and RESOLVED are informative).
    culprit_fraction: share of a frame's largest error a marker needs to be named (0..1).
    merge_frames: ranges of one marker at most this many frames apart are reported as one.
    uncertain_keypoint_sd_m, max_uncertain_fraction: at most this fraction of the solved
        frames may have a keypoint whose sd (3D: sqrt of its covariance's trace, ik.h5
        uncertainty/) exceeds this (real trials, pycgm static, movement, ktk serve: a frame's
        largest 6.6, 17.9 and 23.3 mm median, 32.8 mm at most; 0, 0 and 1.6 % of frames above
        30 mm). Only for trials solved with error bars (ik --uncertainty).
    """

    landmark_rms_m: float = 0.025
    marker_rms_m: float = 0.05
    gross_error_m: float = 0.10
    max_gross_fraction: float = 0.02
    swap_min_error_m: float = 0.03
    swap_ratio: float = 0.5
    swap_frames: int = 3
    static_rms_m: float = 0.01
    static_max_m: float = 0.02
    max_unfilled_gaps: int = 0
    max_flagged_fraction: float = 0.05
    flags: tuple[str, ...] = ("NOT_SOLVED", "UNDERDETERMINED", "NOT_CONVERGED")
    culprit_fraction: float = 0.5
    merge_frames: int = 2
    uncertain_keypoint_sd_m: float = 0.03
    max_uncertain_fraction: float = 0.05


@dataclass(frozen=True)
class Verdict:
    """The checks of one trial; model_filled_samples: marker samples placed from the solved
    pose after the IK (markers.clean.json), which the gap check counts as filled; judged:
    every marker with its class, RMS, static residual and result, worst first."""

    subject: str
    trial: str
    checks: tuple[Check, ...]
    thresholds: Thresholds
    rate_hz: float
    first_frame: int
    model_filled_samples: int = 0
    start_time_s: float = 0.0  # the first sample's time on the trial's clock (s)
    judged: tuple[MarkerJudgement, ...] = ()

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    @property
    def failed(self) -> tuple[Check, ...]:
        return tuple(c for c in self.checks if not c.passed)

    @property
    def markers(self) -> tuple[str, ...]:
        """Markers named by the failing checks, in check order, without repeats."""
        return tuple(dict.fromkeys(m for c in self.failed for m in c.markers))


def unfilled_gap_check(trial: TrialData, t: Thresholds) -> Check:
    """Gaps of the IK's markers left missing (from markers.clean.json): neither cleaning
    (spline, rigid cluster) nor the solved pose (model fill) filled them."""
    first = int(trial.clean.get("first_frame", trial.first_frame))
    used = set(trial.marker_names)
    ranges = []
    for gap in trial.clean.get("gaps", []):
        if gap.get("filled") or gap.get("marker") not in used:
            continue
        start = int(gap["start_frame"]) - first
        ranges.append(
            FrameRange(
                start, start + int(gap["length_frames"]), gap["marker"], note=gap.get("detail", "")
            )
        )
    value = len(ranges)
    passed = value <= t.max_unfilled_gaps
    summary = f"{value} gap(s) left unfilled (limit {t.max_unfilled_gaps})"
    markers = () if passed else ranked_markers(ranges)
    return Check(
        "unfilled_gaps", passed, float(value), t.max_unfilled_gaps, "gaps", summary, markers,
        tuple(ranges),
    )  # fmt: skip


def flagged_check(trial: TrialData, t: Thresholds) -> Check:
    """Fraction of frames with any of the counted flags; ranges carry the flag names."""
    bits = {n: trial.flag_bits[n] for n in t.flags if n in trial.flag_bits}
    mask_bits = sum(bits.values())
    flagged = (trial.flags.astype(np.int64) & mask_bits) != 0
    value = float(flagged.mean()) if trial.n_frames else 0.0
    passed = value <= t.max_flagged_fraction
    ranges = []
    for a, b in runs(flagged, merge_frames=t.merge_frames):
        seen = np.bitwise_or.reduce(trial.flags[a:b].astype(np.int64))
        note = "|".join(n for n, bit in bits.items() if seen & bit)
        ranges.append(FrameRange(a, b, "", note=note))
    summary = (
        f"{int(flagged.sum())} of {trial.n_frames} frames flagged ({value:.1%}, "
        f"limit {t.max_flagged_fraction:.1%}): {', '.join(bits)}"
    )
    return Check(
        "flagged_frames", passed, value, t.max_flagged_fraction, "fraction", summary, (),
        tuple(ranges),
    )  # fmt: skip


def evaluate(trial: TrialData, thresholds: Thresholds | None = None) -> Verdict:
    """The verdict of a trial against thresholds (defaults: Thresholds())."""
    t = thresholds or Thresholds()
    judged = judge_markers(trial, t.marker_rms_m)
    # most specific first: the markers named by the first failing checks lead the list
    checks = (
        static_fit_check(trial, t),
        swap_check(trial, t),
        gross_error_check(trial, t),
        marker_rms_check(judged, t.marker_rms_m),
        landmark_rms_check(trial, t.landmark_rms_m, t.culprit_fraction, t.merge_frames),
        unfilled_gap_check(trial, t),
        flagged_check(trial, t),
    )
    uncertain = uncertainty_check(trial, t)  # with error bars only
    checks += (uncertain,) if uncertain is not None else ()
    model = int(trial.clean.get("gap_summary", {}).get("model_filled_samples", 0))
    return Verdict(
        trial.subject, trial.name, checks, t, trial.rate_hz, trial.first_frame, model,
        trial.start_time_s, judged,
    )  # fmt: skip


def check_dict(
    check: Check, *, rate_hz: float, first_frame: int, start_time_s: float = 0.0
) -> dict:
    """One check as JSON-ready data (ranges with indices, stored frame numbers and seconds on
    the trial's clock)."""
    return {
        "name": check.name,
        "passed": check.passed,
        "value": check.value,
        "limit": check.limit,
        "unit": check.unit,
        "summary": check.summary,
        "markers": list(check.markers),
        "ranges": [
            r.to_dict(rate_hz=rate_hz, first_frame=first_frame, start_time_s=start_time_s)
            for r in check.ranges
        ],
        "also_above_limit": list(check.also),
    }


def verdict_dict(verdict: Verdict) -> dict:
    """The verdict as JSON-ready data: verdict.json."""
    kw = {
        "rate_hz": verdict.rate_hz,
        "first_frame": verdict.first_frame,
        "start_time_s": verdict.start_time_s,
    }
    return {
        "format": VERDICT_FORMAT,
        "version": VERDICT_VERSION,
        "subject": verdict.subject,
        "trial": verdict.trial,
        "verdict": "pass" if verdict.passed else "fail",
        "passed": verdict.passed,
        "failed_checks": [c.name for c in verdict.failed],
        "markers": list(verdict.markers),
        "model_filled_samples": verdict.model_filled_samples,
        "frame_numbering": "index: 0-based sample; frame: as stored (first_frame + index)",
        "thresholds": dataclasses.asdict(verdict.thresholds),
        "checks": [check_dict(c, **kw) for c in verdict.checks],
        "markers_by_class": [
            {"marker": j.name, "kind": j.kind, "rms_m": j.rms_m, "static_error_m": j.static_m,
             "beyond_static_m": j.beyond_static_m, "limit_m": j.limit_m, "passed": j.passed,
             "note": j.note}
            for j in verdict.judged
        ],
    }  # fmt: skip
