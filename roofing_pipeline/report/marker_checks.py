"""Marker errors judged by class and against what the model reached on the static.

OpenSim's best practice trusts bony landmarks most, clusters and soft tissue less, and does not
expect a model to follow what it lacks (an acromion on a trunk without a shoulder girdle). The
classes come from the marker set (model.markerset.marker_kinds, recorded by the IK in
ik_report.json); a marker's static residual is its error in the subject's static fit after
marker placement: what the model could reach there (a fixed landmark the model did not meet),
which the trial is not blamed for again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from roofing_pipeline.report.ranges import FrameRange, marker_ranges, runs
from roofing_pipeline.report.trial_data import TrialData, nan_rms

LANDMARK, TECHNICAL, UNFOLLOWED = "landmark", "technical", "unfollowed"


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
class MarkerJudgement:
    """One marker over the trial (m): its class, RMS, static residual (None: unknown), the RMS
    beyond that residual, its limit and result (None for a class not judged), its note."""

    name: str
    kind: str
    rms_m: float
    static_m: float | None
    beyond_static_m: float
    limit_m: float | None
    passed: bool | None
    note: str


def mm(value_m: float | None) -> str:
    return "n/a" if value_m is None else f"{value_m * 1000:.1f} mm"


def ranked_markers(ranges: list[FrameRange]) -> tuple[str, ...]:
    """Markers of the ranges, most frames first (ties: largest peak first)."""
    frames: dict[str, int] = {}
    peaks: dict[str, float] = {}
    for r in ranges:
        frames[r.marker] = frames.get(r.marker, 0) + r.frames
        peaks[r.marker] = max(peaks.get(r.marker, 0.0), np.nan_to_num(r.peak_m))
    return tuple(sorted(frames, key=lambda m: (-frames[m], -peaks[m])))


def _columns(trial: TrialData, kinds: tuple[str, ...]) -> list[int]:
    info = trial.marker_info
    return [k for k, n in enumerate(trial.marker_names) if info[n]["kind"] in kinds]


def judge_markers(trial: TrialData, limit_m: float) -> tuple[MarkerJudgement, ...]:
    """Every marker seen in the trial, worst first: landmarks and technical markers judged by
    their RMS beyond their static residual against `limit_m`; unfollowed ones only shown."""
    info, rms = trial.marker_info, trial.per_marker_rms_m()
    out = []
    for name, value in rms.items():
        kind, static = info[name]["kind"], info[name]["static_error_m"]
        beyond = math.sqrt(max(value**2 - (static or 0.0) ** 2, 0.0))
        limit = None if kind == UNFOLLOWED else limit_m
        passed = None if limit is None else beyond <= limit
        out.append(MarkerJudgement(name, kind, value, static, beyond, limit, passed,
                                   info[name]["note"]))  # fmt: skip
    return tuple(sorted(out, key=lambda j: -j.beyond_static_m))


def landmark_rms_check(trial: TrialData, limit_m: float, culprit_fraction: float, merge: int):
    """Mean over frames of the landmarks' per-frame RMS (the technical markers' in a set
    without landmarks); failing names the landmarks above the limit carrying at least
    culprit_fraction of the worst one's RMS, and the frames above it."""
    cols = _columns(trial, (LANDMARK,)) or _columns(trial, (TECHNICAL,))
    e = trial.errors_m[:, cols]
    rms = nan_rms(e, axis=1)
    per_marker = np.nan_to_num(nan_rms(e, axis=0))  # a landmark never seen: 0
    value = float(np.nanmean(rms)) if np.isfinite(rms).any() else None
    passed = value is not None and value <= limit_m
    markers: tuple[str, ...] = ()
    ranges: tuple[FrameRange, ...] = ()
    if not passed and value is not None:
        per = {trial.marker_names[c]: v for c, v in zip(cols, per_marker, strict=True)}
        worst = sorted(per, key=per.get, reverse=True)
        floor = max(limit_m, culprit_fraction * per[worst[0]])
        markers = tuple(m for m in worst if per[m] >= floor) or (worst[0],)
        high = np.nan_to_num(rms, nan=0.0) > limit_m
        ranges = tuple(FrameRange(a, b, "", float(np.nanmax(rms[a:b])))
                       for a, b in runs(high, merge_frames=merge))  # fmt: skip
    summary = f"landmark RMS, mean over frames {mm(value)} (limit {mm(limit_m)})"
    if not passed and value is not None and _most_off(per_marker, limit_m, ranges, len(rms)):
        summary += (": most landmarks are off in most frames, as when the subject folder is "
                    "not this trial's subject's (another subject, or a wrong static)")  # fmt: skip
    return Check("landmark_rms", passed, value, limit_m, "m", summary, markers, ranges)


def _most_off(per_marker_m: np.ndarray, limit_m: float, ranges, frames: int) -> bool:
    """Half the landmarks above the limit over the trial (per_marker_m: their RMS) and the
    limit passed in half the frames: the whole body misfits, not a marker or a moment."""
    above = sum(r.frames for r in ranges) >= frames / 2
    return above and float(np.mean(per_marker_m > limit_m)) >= 0.5


def marker_rms_check(judged: tuple[MarkerJudgement, ...], limit_m: float) -> Check:
    """Each landmark's and technical marker's RMS beyond its static residual; failing names
    those above the limit, worst first."""
    rated = [j for j in judged if j.passed is not None]
    value = max((j.beyond_static_m for j in rated), default=None)
    failing = tuple(j.name for j in rated if not j.passed)
    worst = f" ({rated[0].name})" if rated else ""
    summary = (f"largest RMS of a landmark or technical marker beyond its static residual "
               f"{mm(value)}{worst} (limit {mm(limit_m)})")  # fmt: skip
    return Check("marker_rms", not failing, value, limit_m, "m", summary, failing)


def gross_frames(trial: TrialData, gross_error_m: float) -> np.ndarray:
    """(F,) True where a landmark or technical marker is beyond `gross_error_m`."""
    e = trial.errors_m[:, _columns(trial, (LANDMARK, TECHNICAL))]
    return (np.where(np.isfinite(e), e, 0.0) > gross_error_m).any(axis=1)


def gross_error_check(trial: TrialData, t) -> Check:
    """Fraction of frames where a landmark or technical marker is beyond t.gross_error_m (a
    swap, a mislabel, a marker off its place); failing names, per frame, the markers beyond it
    carrying at least t.culprit_fraction of that frame's largest error, grouped in ranges."""
    cols = _columns(trial, (LANDMARK, TECHNICAL))
    errors = trial.errors_m[:, cols]
    names = tuple(trial.marker_names[c] for c in cols)
    e = np.where(np.isfinite(errors), errors, 0.0)
    high = e > t.gross_error_m
    gross = high.any(axis=1)
    value = float(gross.mean()) if trial.n_frames else 0.0
    passed = value <= t.max_gross_fraction
    markers: tuple[str, ...] = ()
    ranges: tuple[FrameRange, ...] = ()
    also: tuple[str, ...] = ()
    if not passed:
        culprit = high & (e >= t.culprit_fraction * e.max(axis=1, initial=0.0)[:, None])
        found = marker_ranges(culprit, errors, names, merge_frames=t.merge_frames)
        markers, ranges = ranked_markers(found), tuple(found)
        also = tuple(names[k] for k in np.argsort(-high.sum(axis=0), kind="stable")
                     if high[:, k].any() and names[k] not in markers)  # fmt: skip
    summary = (f"{int(gross.sum())} of {trial.n_frames} frames ({value:.1%}) with a landmark or "
               f"technical marker beyond {mm(t.gross_error_m)} (limit "
               f"{t.max_gross_fraction:.1%} of frames)")  # fmt: skip
    return Check("gross_errors", passed, value, t.max_gross_fraction, "fraction", summary,
                 markers, ranges, also)  # fmt: skip


def static_fit_check(trial: TrialData, t) -> Check:
    """The subject's static fit after placement at its fixed landmarks (those placement kept
    where the model has them: what the model reached on the static), as OpenSim's best
    practice judges a scaling: RMS <= t.static_rms_m and largest <= t.static_max_m."""
    info = trial.marker_info
    fixed = {
        n: i["static_error_m"]
        for n, i in info.items()
        if i["fixed"] and i["kind"] == LANDMARK and i["static_error_m"] is not None
    }
    if not fixed:
        return Check("static_fit", True, None, t.static_max_m, "m",
                     "no fixed landmark with a static fit (placed markers fit the static by "
                     "construction; an imported scaled model has none)")  # fmt: skip
    values = np.array(list(fixed.values()))
    rms, peak = float(np.sqrt(np.mean(values**2))), float(values.max())
    passed = rms <= t.static_rms_m and peak <= t.static_max_m
    named = tuple(sorted((n for n, v in fixed.items() if v > t.static_max_m),
                         key=lambda n: -fixed[n]))  # fmt: skip
    if not passed and not named:
        named = (max(fixed, key=fixed.get),)
    summary = (
        f"fixed landmarks in the static fit after placement: RMS {mm(rms)} (limit "
        f"{mm(t.static_rms_m)}), largest {mm(peak)} (limit {mm(t.static_max_m)})"
    )
    return Check("static_fit", passed, peak, t.static_max_m, "m", summary, () if passed else named)
