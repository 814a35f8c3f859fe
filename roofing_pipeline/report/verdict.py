"""The verdict of a trial: marker errors, unfilled gaps and flagged frames against thresholds.

A failing check names what is responsible: the markers and the frame ranges. For the
maximum error, the markers responsible in a frame are those above the limit that carry at
least `culprit_fraction` of that frame's largest error: a marker swap or a mislabelled marker
shows its own large error, while its neighbours, pulled along by the fit, stay well below it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.report.ranges import FrameRange, marker_ranges, runs
from roofing_pipeline.report.trial_data import TrialData

VERDICT_FORMAT = "roofing-pipeline trial verdict"
VERDICT_VERSION = 1


@dataclass(frozen=True)
class Thresholds:
    """Limits of a passing trial; every default of the verdict lives here.

    rms_mean_m: mean over frames of the per-frame marker RMS (OpenSim guideline: 2 cm).
    max_error_m: largest marker error of any frame (OpenSim guideline: 4 cm).
    max_unfilled_gaps: gaps of marker-set markers that cleaning left missing.
    max_flagged_fraction: fraction of frames carrying any of `flags`.
    flags: FrameFlag names that count as flagged (FILLED_MARKERS, RESOLVED are informative).
    culprit_fraction: share of a frame's largest error a marker needs to be named (0..1).
    merge_frames: ranges of one marker at most this many frames apart are reported as one.
    """

    rms_mean_m: float = 0.02
    max_error_m: float = 0.04
    max_unfilled_gaps: int = 0
    max_flagged_fraction: float = 0.05
    flags: tuple[str, ...] = ("NOT_SOLVED", "UNDERDETERMINED", "HIGH_ERROR", "NOT_CONVERGED")
    culprit_fraction: float = 0.5
    merge_frames: int = 2


@dataclass(frozen=True)
class Check:
    """One criterion: value against limit (unit "m", "gaps" or "fraction"; value None = no data).

    markers: markers responsible when failing, worst first; ranges: where it happens;
    also: markers above the limit that were not named (pulled along by the fit).
    """

    name: str
    passed: bool
    value: float | None
    limit: float
    unit: str
    summary: str
    markers: tuple[str, ...] = ()
    ranges: tuple[FrameRange, ...] = ()
    also: tuple[str, ...] = ()


@dataclass(frozen=True)
class Verdict:
    """The checks of one trial; model_filled_samples: marker samples placed from the solved
    pose after the IK (markers.clean.json), which the gap check counts as filled."""

    subject: str
    trial: str
    checks: tuple[Check, ...]
    thresholds: Thresholds
    rate_hz: float
    first_frame: int
    model_filled_samples: int = 0
    start_time_s: float = 0.0  # the first sample's time on the trial's clock (s)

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


def _mm(value_m: float | None) -> str:
    return "n/a" if value_m is None else f"{value_m * 1000:.1f} mm"


def _ranked(ranges: list[FrameRange]) -> tuple[str, ...]:
    """Markers of the ranges, most frames first (ties: largest peak first)."""
    frames: dict[str, int] = {}
    peaks: dict[str, float] = {}
    for r in ranges:
        frames[r.marker] = frames.get(r.marker, 0) + r.frames
        peaks[r.marker] = max(peaks.get(r.marker, 0.0), np.nan_to_num(r.peak_m))
    return tuple(sorted(frames, key=lambda m: (-frames[m], -peaks[m])))


def rms_check(trial: TrialData, t: Thresholds) -> Check:
    """Mean per-frame RMS; failing names the markers of largest RMS and the frames above it.

    Named: markers whose RMS over the trial is above the limit and at least culprit_fraction
    of the worst marker's.
    """
    rms = trial.frame_rms_m
    value = float(np.nanmean(rms)) if np.isfinite(rms).any() else None
    passed = value is not None and value <= t.rms_mean_m
    per_marker = trial.per_marker_rms_m()
    worst = sorted(per_marker, key=per_marker.get, reverse=True)
    markers: tuple[str, ...] = ()
    ranges: tuple[FrameRange, ...] = ()
    also: tuple[str, ...] = ()
    if not passed and worst:
        floor = max(t.rms_mean_m, t.culprit_fraction * per_marker[worst[0]])
        markers = tuple(m for m in worst if per_marker[m] >= floor) or (worst[0],)
        also = tuple(m for m in worst if t.rms_mean_m < per_marker[m] < floor)
        high = np.nan_to_num(rms, nan=0.0) > t.rms_mean_m
        ranges = tuple(
            FrameRange(a, b, "", float(np.nanmax(rms[a:b])))
            for a, b in runs(high, merge_frames=t.merge_frames)
        )
    summary = f"mean marker RMS {_mm(value)} (limit {_mm(t.rms_mean_m)})"
    return Check(
        "marker_rms_mean", passed, value, t.rms_mean_m, "m", summary, markers, ranges, also
    )


def max_check(trial: TrialData, t: Thresholds) -> Check:
    """Largest marker error; failing names the culprit markers per frame range."""
    errors = trial.errors_m
    finite = np.isfinite(errors)
    value = float(errors[finite].max()) if finite.any() else None
    passed = value is not None and value <= t.max_error_m
    e = np.where(finite, errors, 0.0)
    high = e > t.max_error_m
    culprit = high & (e >= t.culprit_fraction * e.max(axis=1, initial=0.0)[:, None])
    ranges = marker_ranges(culprit, errors, trial.marker_names, merge_frames=t.merge_frames)
    markers = _ranked(ranges)
    also = tuple(
        trial.marker_names[k]
        for k in np.argsort(-high.sum(axis=0), kind="stable")
        if high[:, k].any() and trial.marker_names[k] not in markers
    )
    summary = f"largest marker error {_mm(value)} (limit {_mm(t.max_error_m)})"
    return Check(
        "marker_max", passed, value, t.max_error_m, "m", summary, markers, tuple(ranges), also
    )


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
    markers = () if passed else _ranked(ranges)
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
    checks = tuple(f(trial, t) for f in (rms_check, max_check, unfilled_gap_check, flagged_check))
    model = int(trial.clean.get("gap_summary", {}).get("model_filled_samples", 0))
    start = float(trial.time_s[0]) if len(trial.time_s) else 0.0
    return Verdict(
        trial.subject, trial.name, checks, t, trial.rate_hz, trial.first_frame, model, start
    )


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
    }
