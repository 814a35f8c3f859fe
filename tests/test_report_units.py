"""Report building blocks on small hand-made trials: ranges, verdict, figures, .mot, HTML."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from roofing_pipeline.errors import InputFileError
from roofing_pipeline.ik.flags import FrameFlag
from roofing_pipeline.report import fig_markers, fig_trajectories
from roofing_pipeline.report.html import Markup, esc, table
from roofing_pipeline.report.ranges import FrameRange, runs
from roofing_pipeline.report.references import read_mot
from roofing_pipeline.report.trial_data import TrialData
from roofing_pipeline.report.verdict import Thresholds, evaluate, verdict_dict

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
KEYPOINTS = ("pelvis", "r_knee", "l_hip")
COORDS = ("pelvis_tx", "pelvis_rz", "r_knee_Z")


def make_trial(errors_m: np.ndarray, *, flags=None, clean=None, present=None, filled=None):
    """A TrialData of F frames, M markers m0..m{M-1}, 3 keypoints (r_knee a hinge), 100 Hz."""
    F, M = errors_m.shape
    rng = np.random.default_rng(0)
    time_s = np.arange(F) / 100.0
    return TrialData(
        folder=Path("trial"),
        name="walk",
        subject="S1",
        rate_hz=100.0,
        first_frame=1,
        time_s=time_s,
        marker_names=tuple(f"m{k}" for k in range(M)),
        errors_m=errors_m,
        present=np.ones((F, M), bool) if present is None else present,
        filled=np.zeros((F, M), bool) if filled is None else filled,
        flags=np.zeros(F, np.uint16) if flags is None else flags,
        flag_bits={f.name: int(f) for f in FrameFlag if f},
        keypoint_names=KEYPOINTS,
        hinge=np.array([False, True, False]),
        zxy_deg=rng.normal(size=(F, 3, 3)),
        keypoints_lab_m=rng.normal(size=(F, 3, 3)),
        coordinate_names=COORDS,
        coordinates=rng.normal(size=(F, 3)) * 0.1,
        coordinate_units=tuple("m" if c.startswith("pelvis_t") else "rad" for c in COORDS),
        attrs={},
        report={"flag_counts": {}},
        clean=clean or {"first_frame": 1, "gaps": []},
    )


def swap_errors(F=200, M=6, swap=(50, 150), pair=(1, 4), seed=1):
    """Small errors everywhere; in the swap frames the pair is 30 cm off, a neighbour 12 cm."""
    rng = np.random.default_rng(seed)
    e = np.abs(rng.normal(0.004, 0.002, size=(F, M)))
    a, b = swap
    e[a:b, list(pair)] = 0.30 + rng.normal(0, 0.01, size=(b - a, 2))
    e[a:b, 2] = 0.12  # pulled along by the fit: a gross error, but well below the pair's
    return e


def test_runs_and_merging():
    mask = np.zeros(20, bool)
    mask[[2, 3, 4, 7, 8, 15]] = True
    assert runs(mask) == [(2, 5), (7, 9), (15, 16)]
    assert runs(mask, merge_frames=2) == [(2, 9), (15, 16)]
    assert runs(np.zeros(5, bool)) == []
    r = FrameRange(50, 150, "m1", 0.3).to_dict(rate_hz=100.0, first_frame=1)
    assert (r["first_index"], r["last_index"], r["first_frame"], r["last_frame"]) == (
        50,
        149,
        51,
        150,
    )
    assert r["start_s"] == 0.5 and r["frames"] == 100
    # seconds on the trial's clock: a TRC whose Time column starts at 2 s
    late = FrameRange(50, 150).to_dict(rate_hz=100.0, first_frame=1, start_time_s=2.0)
    assert (late["start_s"], late["end_s"]) == (2.5, 3.49)


def test_clean_trial_passes():
    rng = np.random.default_rng(2)
    trial = make_trial(np.abs(rng.normal(0.005, 0.002, size=(100, 5))))
    verdict = evaluate(trial)
    assert verdict.passed and verdict.markers == ()
    data = verdict_dict(verdict)
    assert data["verdict"] == "pass" and json.dumps(data, allow_nan=False)


def test_swap_names_the_two_markers_and_their_frames():
    trial = make_trial(swap_errors())
    verdict = evaluate(trial)
    assert not verdict.passed
    by_name = {c.name: c for c in verdict.checks}
    peak = by_name["gross_errors"]
    assert set(peak.markers) == {"m1", "m4"} and peak.value == pytest.approx(0.5)
    assert {(r.marker, r.start, r.stop) for r in peak.ranges} == {("m1", 50, 150), ("m4", 50, 150)}
    assert peak.also == ("m2",)
    rms = by_name["marker_rms"]  # the neighbour's own RMS is high too, after the pair's
    assert set(rms.markers[:2]) == {"m1", "m4"} and rms.markers[2:] == ("m2",)
    assert set(verdict.markers[:2]) == {"m1", "m4"}
    data = verdict_dict(verdict)
    ranges = next(c for c in data["checks"] if c["name"] == "gross_errors")["ranges"]
    assert {(r["first_frame"], r["last_frame"]) for r in ranges} == {(51, 150)}
    assert [m["marker"] for m in data["markers_by_class"][:2]] in (["m1", "m4"], ["m4", "m1"])


def test_unfilled_gaps_and_flagged_frames():
    F = 100
    flags = np.zeros(F, np.uint16)
    flags[10:20] = FrameFlag.NOT_SOLVED
    flags[30:40] = FrameFlag.FILLED_MARKERS  # informative, not counted
    gaps = [
        {"marker": "m0", "start_frame": 11, "length_frames": 10, "method": "none",
         "filled": False, "detail": "too long"},
        {"marker": "m1", "start_frame": 31, "length_frames": 10, "method": "spline",
         "filled": True, "detail": ""},
        {"marker": "other", "start_frame": 1, "length_frames": 5, "method": "none",
         "filled": False, "detail": "not in the marker set"},
    ]  # fmt: skip
    e = np.full((F, 3), 0.005)
    e[10:20, 0] = np.nan
    trial = make_trial(e, flags=flags, clean={"first_frame": 1, "gaps": gaps})
    verdict = evaluate(trial)
    by_name = {c.name: c for c in verdict.checks}
    gap = by_name["unfilled_gaps"]
    assert not gap.passed and gap.value == 1 and gap.markers == ("m0",)
    assert (gap.ranges[0].start, gap.ranges[0].stop) == (10, 20)
    flagged = by_name["flagged_frames"]
    assert flagged.value == pytest.approx(0.1) and not flagged.passed
    assert [(r.start, r.stop, r.note) for r in flagged.ranges] == [(10, 20, "NOT_SOLVED")]
    relaxed = dataclasses.replace(Thresholds(), max_unfilled_gaps=1, max_flagged_fraction=0.2)
    assert evaluate(trial, relaxed).passed


def test_no_solved_frame_fails():
    verdict = evaluate(make_trial(np.full((10, 3), np.nan)))
    by_name = {c.name: c for c in verdict.checks}
    assert by_name["landmark_rms"].value is None and not by_name["landmark_rms"].passed
    assert not verdict.passed and verdict.judged == ()


def test_gap_codes_follow_the_clean_report_methods():
    F, M = 50, 3
    present = np.ones((F, M), bool)
    present[5:10, 0] = present[20:40, 1] = present[30:35, 2] = False
    filled = ~present
    filled[30:35, 2] = False
    gaps = [
        {"marker": "m0", "start_frame": 6, "length_frames": 5, "method": "spline",
         "filled": True},
        {"marker": "m1", "start_frame": 21, "length_frames": 20, "method": "rigid_body",
         "filled": True},
        {"marker": "m2", "start_frame": 31, "length_frames": 5, "method": "none",
         "filled": False},
    ]  # fmt: skip
    trial = make_trial(
        np.full((F, M), 0.005),
        present=present,
        filled=filled,
        clean={"first_frame": 1, "gaps": gaps},
    )
    codes = fig_markers.gap_codes(trial)
    assert (
        set(codes[5:10, 0]) == {2} and set(codes[20:40, 1]) == {3} and set(codes[30:35, 2]) == {1}
    )
    assert (codes[present] == 0).all()
    fig = fig_markers.gap_map_figure(trial)
    assert fig is not None and fig.png.startswith(PNG_MAGIC)
    assert fig_markers.gap_map_figure(make_trial(np.full((F, M), 0.005))) is None


def test_keypoint_panels_hinges_have_flexion_only():
    trial = make_trial(np.full((20, 2), 0.005))
    rows = fig_trajectories.keypoint_angle_panels(trial)
    assert [len(r) for r in rows] == [3, 1, 3]
    assert rows[1][0].title == "r_knee flexion (Z)"
    image = fig_trajectories.keypoint_angle_figure(trial)
    assert all(labels == ("IK",) for labels in image.series.values())
    assert len(image.series) == 7
    traces, layout = image.spec["data"], image.spec["layout"]
    assert len(traces) == 7 and "yaxis7" in layout and "yaxis8" not in layout
    assert [t.get("yaxis", "y") for t in traces][:2] == ["y", "y2"]  # one axes per dof
    knee = traces[3]  # r_knee flexion: the fourth panel
    np.testing.assert_allclose(knee["y"], np.round(trial.zxy_deg[:, 1, 0], 2))  # 0.01 deg
    assert [a["text"] for a in layout["annotations"]][3] == "r_knee flexion (Z)"
    assert json.dumps(image.spec, allow_nan=False)  # NaN-free JSON for plotly.js


def write_mot(path: Path, names, rows, *, in_degrees=True) -> Path:
    header = f"ref\nversion=1\nnRows={len(rows)}\ninDegrees={'yes' if in_degrees else 'no'}\n"
    lines = ["\t".join(("time", *names))] + ["\t".join(f"{v:.6f}" for v in r) for r in rows]
    path.write_text(header + "endheader\n" + "\n".join(lines) + "\n")
    return path


def test_reference_mot_overlays_shared_columns(tmp_path):
    trial = make_trial(np.full((20, 2), 0.005))
    rows = [(t, 0.9, 30.0, 45.0) for t in trial.time_s]
    mot = read_mot(write_mot(tmp_path / "ref.mot", ("pelvis_ty", "pelvis_rz", "r_knee_Z"), rows))
    assert mot.columns["pelvis_ty"][0] == pytest.approx(0.9)  # translation stays in metres
    assert mot.columns["pelvis_rz"][0] == pytest.approx(np.deg2rad(30.0))
    panels = fig_trajectories.coordinate_panels(trial, reference=mot)
    assert [p.title for p in panels] == ["pelvis_rz", "r_knee_Z"]
    assert [s.label for s in panels[1].series] == ["IK", "reference"]
    assert panels[1].series[1].values[0] == pytest.approx(45.0)  # displayed in degrees
    image = fig_trajectories.coordinate_figure(trial, reference=mot)
    assert image.series == {"pelvis_rz": ("IK", "reference"), "r_knee_Z": ("IK", "reference")}
    unrelated = read_mot(write_mot(tmp_path / "other.mot", ("hip_flexion_r",), [(0.0, 1.0)]))
    assert fig_trajectories.coordinate_figure(trial, reference=unrelated) is None
    assert fig_trajectories.coordinate_figure(trial) is None


def test_bad_mot_names_the_file(tmp_path):
    path = tmp_path / "bad.mot"
    path.write_text("time\tx\n0\t1\n")
    with pytest.raises(InputFileError, match=r"bad\.mot: no 'endheader'"):
        read_mot(path)


def test_marker_figures_render():
    trial = make_trial(swap_errors())
    t = Thresholds()
    image = fig_markers.marker_error_figure(trial, t)
    labels = image.series["marker error per frame"]
    assert "2.5 cm landmark RMS limit" in labels and "10 cm gross error" in labels
    guides = [s["y0"] for s in image.spec["layout"]["shapes"] if s["type"] == "line"]
    assert guides == pytest.approx([25.0, 100.0])  # mm
    peak = image.spec["data"][1]["y"]
    assert max(peak) == pytest.approx(trial.frame_max_m.max() * 1000, abs=0.005)  # 0.01 mm
    bars = fig_markers.marker_bar_figure(
        trial.per_marker_rms_m(), fig_markers.trial_guides(t), title="rms", xlabel="mm"
    )
    assert bars.png.startswith(PNG_MAGIC)


def test_html_escapes_text_but_not_markup():
    assert esc('<a href="x">') == "&lt;a href=&quot;x&quot;&gt;"
    html = table(("a", "b"), [("<b>", Markup("<i>ok</i>"))])
    assert "&lt;b&gt;" in html and "<i>ok</i>" in html


def test_the_error_bars_row_counts_frames_above_the_limit_and_names_the_keypoint():
    """uncertain_frames: a frame's largest keypoint sd in 3D against 30 mm; no row for a
    trial solved without error bars."""
    F = 100
    trial = make_trial(np.full((F, 3), 0.005))
    assert "uncertain_frames" not in {c.name for c in evaluate(trial).checks}
    sd = np.full((F, 3, 3), 0.01 / np.sqrt(3))  # 10 mm in 3D everywhere
    sd[40:50, 2] = 0.04 / np.sqrt(3)  # 40 mm on the third keypoint for 10 frames
    sd[45, 2] = 0.05 / np.sqrt(3)
    sd[90:] = np.nan  # not solved: not counted
    trial = dataclasses.replace(trial, keypoints_sd_m=sd)
    check = {c.name: c for c in evaluate(trial).checks}["uncertain_frames"]
    assert check.value == pytest.approx(10 / 90) and not check.passed
    (r,) = check.ranges
    assert (r.start, r.stop, r.note) == (40, 50, KEYPOINTS[2])
    assert r.peak_m == pytest.approx(0.05)
    assert "10 of 90 solved frames" in check.summary and "largest 50.0 mm" in check.summary
    relaxed = dataclasses.replace(Thresholds(), uncertain_keypoint_sd_m=0.06)
    assert {c.name: c for c in evaluate(trial, relaxed).checks}["uncertain_frames"].passed


def test_the_joint_angle_plot_shades_two_sd_about_each_angle():
    F = 50
    trial = make_trial(np.full((F, 3), 0.005))
    sd = np.full((F, 3, 3), 1.5)
    trial = dataclasses.replace(trial, zxy_sd_deg=sd)
    spec = fig_trajectories.keypoint_angle_figure(trial).spec
    bands = [t for t in spec["data"] if t.get("fill") == "tonexty"]
    lines = [t for t in spec["data"] if t.get("name") == "IK"]
    assert len(bands) == len(lines) == 7  # 3 + 1 (hinge) + 3 panels
    i = spec["data"].index(bands[0])
    lower, upper, line = spec["data"][i - 1], bands[0], spec["data"][i + 1]
    np.testing.assert_allclose(np.array(upper["y"]) - np.array(lower["y"]), 6.0, atol=0.02)
    np.testing.assert_allclose(np.array(upper["y"]) - np.array(line["y"]), 3.0, atol=0.02)
    assert upper["name"] == "IK \u00b1 2 sd" and upper["showlegend"]
    assert not any(t.get("fill") for t in fig_trajectories.keypoint_angle_figure(
        make_trial(np.full((F, 3), 0.005))).spec["data"])  # fmt: skip
