"""The verdict by marker class, against the static fit, and swaps, on small hand-made trials.

The real trials and their planted faults are in tests/test_pig_pose2sim.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_report_units import make_trial

from roofing_pipeline.report.swaps import swapped_partner
from roofing_pipeline.report.verdict import evaluate, verdict_dict


def _classed(errors, kinds, *, static=None, fixed=(), notes=None, **kw):
    """make_trial whose ik_report.json records each marker's class, static error, note."""
    trial = make_trial(errors, **kw)
    record = {
        name: {"kind": kind, "weight": 1.0, "fixed": name in fixed,
               "static_error_m": (static or {}).get(name), "note": (notes or {}).get(name, "")}
        for name, kind in zip(trial.marker_names, kinds, strict=True)
    }  # fmt: skip
    return dataclasses.replace(trial, report={"flag_counts": {}, "markers": record})


def test_a_marker_the_model_cannot_follow_is_shown_with_why_not_judged():
    """An acromion 8 cm off all trial long (no shoulder girdle) does not fail the trial; a
    landmark as far off does."""
    e = np.full((100, 4), 0.008)
    e[:, 3] = 0.08
    why = {"m3": "no shoulder girdle"}
    passed = evaluate(_classed(e, ("landmark",) * 3 + ("unfollowed",), notes=why))
    assert passed.passed
    shown = {j.name: j for j in passed.judged}["m3"]
    assert shown.passed is None and shown.limit_m is None and shown.note == "no shoulder girdle"
    assert verdict_dict(passed)["markers_by_class"][0]["note"] == "no shoulder girdle"
    failed = evaluate(_classed(e, ("landmark",) * 4))
    assert not failed.passed and failed.markers[0] == "m3"
    assert {c.name for c in failed.failed} == {"marker_rms", "landmark_rms"}


def test_landmarks_are_judged_tighter_than_the_trial_as_a_whole():
    """Landmarks 3 cm RMS fail even when technical markers fit well; 3 cm technical pass."""
    e = np.full((100, 6), 0.005)
    e[:, :3] = 0.03
    kinds = ("landmark",) * 3 + ("technical",) * 3
    by_name = {c.name: c for c in evaluate(_classed(e, kinds)).checks}
    assert not by_name["landmark_rms"].passed and by_name["landmark_rms"].value == pytest.approx(
        0.03
    )
    assert set(by_name["landmark_rms"].markers) == {"m0", "m1", "m2"}
    assert by_name["marker_rms"].passed
    assert evaluate(_classed(e, ("technical",) * 3 + ("landmark",) * 3)).passed


def test_each_marker_is_judged_beyond_what_the_model_reached_on_the_static():
    """A fixed landmark the model met 4.5 cm off in the static is not blamed for those 4.5 cm
    again (RMS 6 cm, 4 cm beyond); the static fit itself then fails as OpenSim judges one."""
    e = np.full((100, 3), 0.005)
    e[:, 0] = 0.06
    static = {"m0": 0.045, "m1": 0.004, "m2": 0.004}
    trial = _classed(e, ("landmark",) * 3, static=static, fixed=("m0", "m1", "m2"))
    verdict = evaluate(trial)
    by_name = {c.name: c for c in verdict.checks}
    assert by_name["marker_rms"].passed
    assert by_name["marker_rms"].value == pytest.approx(np.sqrt(0.06**2 - 0.045**2))
    assert not by_name["static_fit"].passed and by_name["static_fit"].markers == ("m0",)
    good = dict(static, m0=0.015)
    assert {c.name: c for c in evaluate(dataclasses.replace(
        trial, report=_classed(e, ("landmark",) * 3, static=good, fixed=("m0", "m1", "m2")
                               ).report)).checks}["static_fit"].passed  # fmt: skip


def test_a_swap_is_found_where_each_marker_sits_at_the_others_model_marker():
    """Labels a and b exchanged for 20 frames; c off its model marker by as much but onto no
    other (a marker the model cannot follow) is never taken for a swap."""
    rng = np.random.default_rng(3)
    F, M = 60, 4
    spread = np.array([[0.0, 0.0, 0.0], [0.2, 0.0, 0.0], [0.0, 0.4, 0.0], [0.4, 0.4, 0.0]])
    model = spread + rng.normal(0.0, 0.2, (F, 1, 3))  # a body 20-57 cm across, moving
    measured = model + rng.normal(0.0, 0.003, (F, M, 3))
    measured[20:40, [0, 1]] = measured[20:40, [1, 0]]
    measured[:, 2, 2] += 0.2
    partner = swapped_partner(measured, model, min_error_m=0.03, ratio=0.5)
    assert (partner[20:40, 0] == 1).all() and (partner[20:40, 1] == 0).all()
    assert (partner[:20, :2] == -1).all() and (partner[:, 2:] == -1).all()
    errors = np.linalg.norm(model - measured, axis=2)
    trial = _classed(errors, ("landmark", "landmark", "unfollowed", "landmark"))
    trial = dataclasses.replace(trial, measured_lab_m=measured, model_markers_lab_m=model)
    swaps = {c.name: c for c in evaluate(trial).checks}["marker_swaps"]
    assert not swaps.passed and set(swaps.markers) == {"m0", "m1"} and swaps.value == 20
    assert {(r.start, r.stop, r.note) for r in swaps.ranges} == {
        (20, 40, "swapped with m1"), (20, 40, "swapped with m0")}  # fmt: skip
    short = measured.copy()
    short[20:40, [0, 1]] = short[20:40, [1, 0]]  # swapped back
    short[30:32, [0, 1]] = short[30:32, [1, 0]]  # two frames only: a glitch, not a swap
    trial = dataclasses.replace(trial, measured_lab_m=short,
                                errors_m=np.linalg.norm(model - short, axis=2))  # fmt: skip
    assert {c.name: c for c in evaluate(trial).checks}["marker_swaps"].passed
