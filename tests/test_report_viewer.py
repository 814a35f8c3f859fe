"""The 3D viewer's data on small hand-made trials: subsampling, units, fill and flag marks."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
from test_report_units import make_trial
from viewer_data import unpacked

from roofing_pipeline.ik.flags import FrameFlag
from roofing_pipeline.report.verdict import Thresholds
from roofing_pipeline.report.viewer import (
    flagged_samples,
    viewer_frames,
    viewer_html,
    viewer_payload,
)


def marker_trial(F=40, M=3):
    """make_trial with measured and model markers: model = measured + errors along x."""
    rng = np.random.default_rng(4)
    errors = np.abs(rng.normal(0.01, 0.005, (F, M)))
    errors[5, 1] = 0.05  # above the 4 cm guideline
    errors[7, 2] = np.nan  # missing
    measured = rng.normal(0.0, 0.5, (F, M, 3))
    measured[7, 2] = np.nan
    model = measured + np.stack([errors, 0 * errors, 0 * errors], axis=2)
    present = np.isfinite(errors)
    present[10:12, 0] = False  # a gap, filled by cleaning
    filled = ~present & np.isfinite(errors)
    flags = np.zeros(F, np.uint16)
    flags[5] = FrameFlag.NOT_CONVERGED
    flags[4] = FrameFlag.HIGH_ERROR  # informative only: the class checks judge errors
    flags[6] = FrameFlag.FILLED_MARKERS  # informative only: not marked
    trial = make_trial(errors, flags=flags, present=present, filled=filled)
    return dataclasses.replace(trial, measured_lab_m=measured, model_markers_lab_m=model)


def test_frames_are_subsampled_to_the_budget():
    every = viewer_frames(4000, max_frames=1000)
    assert every.step == 4 and len(every.samples) == 1000 and every.samples[-1] == 3996
    assert viewer_frames(150).step == 1 and len(viewer_frames(1001, max_frames=1000).samples) == 501


def test_payload_units_marks_and_flags():
    trial = marker_trial()
    payload = viewer_payload(trial, Thresholds(), frames=viewer_frames(trial.n_frames))
    kp = np.array(unpacked(payload["keypoints_mm"])[3], float).reshape(-1, 3)
    np.testing.assert_allclose(kp, np.round(trial.keypoints_lab_m[3] * 1000))  # lab frame, mm
    markers = payload["markers"]
    measured, errors = unpacked(markers["measured_mm"]), unpacked(markers["errors_tenth_mm"])
    meas = np.array(measured[5], float).reshape(-1, 3)
    np.testing.assert_allclose(meas, np.round(trial.measured_lab_m[5] * 1000))
    assert errors[5][1] == round(0.05 * 1e4)
    assert errors[7][2] is None and measured[7][6:] == [None] * 3
    assert markers["filled"][10] == "100" and markers["filled"][12] == "000"
    assert payload["guides_mm"] == [25.0, 100.0]
    assert [f["sample"] for f in payload["flagged"]] == [5]
    assert payload["flagged"][0]["flags"] == "NOT_CONVERGED"
    assert len(payload["bones"]) == 1 and payload["bone_sides"] == ["l"]  # pelvis-l_hip only
    json.dumps(payload, allow_nan=False)


def test_flagged_samples_follow_the_thresholds_flags():
    trial = marker_trial()
    only_filled = dataclasses.replace(Thresholds(), flags=("FILLED_MARKERS",))
    assert [f["sample"] for f in flagged_samples(trial, only_filled)] == [6]


def test_html_says_what_is_subsampled_and_cannot_close_its_script():
    trial = marker_trial(F=30)
    trial = dataclasses.replace(trial, marker_names=("a</script>", "b", "c"))
    text = viewer_html(trial, Thresholds(), max_frames=10)
    assert "3D: every 3 samples (33.3 Hz, 10 of 30 frames)" in text
    data = text.split('id="viewer-data">', 1)[1].split("</script>", 1)[0]
    assert json.loads(data)["markers"]["names"][0] == "a</script>"
    no_markers = dataclasses.replace(trial, measured_lab_m=None, model_markers_lab_m=None)
    assert "skeleton only" in viewer_html(no_markers, Thresholds())
